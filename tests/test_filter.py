"""GNSS/INS error-state filter on the synthetic data of ../shared/bench (KF-GINS formats),
whose truth and noise are known. Figures of the C++ reference (KF-GINS, 21 states) on the
1-hour set: horizontal RMSE 0.59 m, max 1.72 m, heading RMSE 0.19 deg (FORMAT.md)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from terranav.core import earth, ins, rotation
from terranav.engine.filter_kernel import GNSS_POS
from terranav.engine.navigator import FilterConfig, ImuNoise, Navigator
from terranav.core.types import GnssData, ImuData

D2R = np.pi / 180.0
LEVER = np.array([0.136, -0.301, -0.184])


def _generate(bench_dir, out, duration):
    subprocess.run([sys.executable, str(bench_dir / "gen_kfgins_data.py"), "--duration", str(duration),
                    "--outdir", str(out)], check=True, stdout=subprocess.DEVNULL)
    d = np.loadtxt(out / "imu.txt")
    g = np.loadtxt(out / "gnss.txt")
    tr = np.loadtxt(out / "truth.nav")
    imu = ImuData(d[:, 0], d[:, 1:4], d[:, 4:7], kind="increment")
    gnss = GnssData(g[:, 0], np.c_[g[:, 1] * D2R, g[:, 2] * D2R, g[:, 3]], std_ned=g[:, 4:7])
    return imu, gnss, tr


@pytest.fixture(scope="module")
def bench10(bench_dir, tmp_path_factory):
    return _generate(bench_dir, tmp_path_factory.mktemp("bench10"), 600)


def kfgins_config(**kw):
    """The noise settings FORMAT.md gives for the reference run (twice the true noise)."""
    noise = ImuNoise.from_datasheet(0.2, 0.2, 10.0, accel_bias_mgal=200.0, gyro_scale_ppm=300.0,
                                    accel_scale_ppm=300.0, corr_time_s=3600.0)
    base = dict(noise=noise, lever_arm_gnss_b=LEVER, init_pos_std=np.full(3, 0.1),
                init_vel_std=np.full(3, 0.01), init_att_std=np.array([0.05, 0.05, 0.2]) * D2R,
                ins=ins.InsOptions(gravity_model="grs80_series"), use_gnss_velocity=False)
    base.update(kw)
    return FilterConfig(**base)


def nav0_of(tr):
    return ins.nav_from([tr[0, 2] * D2R, tr[0, 3] * D2R, tr[0, 4]], tr[0, 5:8], tr[0, 8:11] * D2R)


def errors(nav, tr):
    lla_t = np.c_[tr[:, 2] * D2R, tr[:, 3] * D2R, tr[:, 4]]
    e = earth.lla_to_local_ne(nav[:, :3], lla_t[0]) - earth.lla_to_local_ne(lla_t, lla_t[0])
    hor = np.hypot(e[:, 0], e[:, 1])
    dyaw = rotation.wrap_deg(rotation.quat_to_euler(nav[:, 6:10])[:, 2] / D2R - tr[:, 10])
    return hor, dyaw, e


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def test_forward_filter_10min_accuracy_and_bias_estimates(bench10):
    imu, gnss, tr = bench10
    sol = Navigator(kfgins_config()).run(imu, nav0_of(tr), gnss=gnss)
    hor, dyaw, e = errors(sol.nav, tr)
    # GNSS noise is 1 m per axis; the fused solution must be well below the fixes' 1.41 m
    assert rms(hor) < 0.65
    assert hor.max() < 1.6
    assert rms(dyaw) < 0.25
    # consistency of the reported 1-sigma with the actual error (after convergence)
    k = imu.t - imu.t[0] > 60
    ratio = np.abs(e[k, :2]) / sol.std[k, 0:2]
    assert np.mean(ratio < 3.0) > 0.99
    # the gyro z bias (-3.1 deg/h) is observable in the turns
    bg = sol.updates.estimates[-1][9:12] * 3600 / D2R
    assert abs(bg[2] - (-3.110529)) < 1.5
    assert np.all(np.isfinite(sol.nav)) and np.all(np.isfinite(sol.std))


def test_smoother_beats_forward(bench10):
    imu, gnss, tr = bench10
    sol = Navigator(kfgins_config(smoother=True)).run(imu, nav0_of(tr), gnss=gnss)
    hf, yf, _ = errors(sol.nav, tr)
    hs, ys, _ = errors(sol.smoothed_nav, tr)
    assert rms(hs) < 0.6 * rms(hf)
    assert rms(ys) < rms(yf)


def test_gating_rejects_jumps_and_counts_them(bench10):
    imu, gnss, tr = bench10
    rng = np.random.default_rng(1)
    bad = np.sort(rng.choice(np.arange(100, len(gnss)), 12, replace=False))
    ne = earth.lla_to_local_ne(gnss.lla, gnss.lla[0])
    ne[bad, 0] += 40.0  # 40 m multipath jumps north
    g2 = GnssData(gnss.t, earth.local_ne_to_lla(ne, gnss.lla[0]), std_ned=gnss.std_ned)
    sol = Navigator(kfgins_config()).run(imu, nav0_of(tr), gnss=g2)
    u = sol.updates
    rejected_t = u.t[(u.kind == GNSS_POS) & ~u.accepted]
    assert set(np.round(rejected_t, 3)) == set(np.round(g2.t[bad], 3))
    hor, _, _ = errors(sol.nav, tr)
    assert rms(hor) < 0.7
    off = Navigator(kfgins_config(gate_probability=1.0)).run(imu, nav0_of(tr), gnss=g2)
    assert rms(errors(off.nav, tr)[0]) > rms(hor) + 0.2


def test_measurements_between_imu_epochs_are_applied_at_their_time(bench10):
    """Fixes moved 2.5 ms (half an IMU interval) earlier, positions moved consistently:
    the accuracy must not degrade (the INS is propagated to the exact epoch)."""
    imu, gnss, tr = bench10
    dt = 0.0025
    lla_t = np.c_[tr[:, 2] * D2R, tr[:, 3] * D2R, tr[:, 4]]
    v = np.c_[[np.interp(gnss.t - dt, tr[:, 1], tr[:, 5 + i]) for i in range(3)]].T
    # the antenna moved by v_n * dt (NED; lla_to_local_ne's third axis is down)
    ne = earth.lla_to_local_ne(gnss.lla, lla_t[0]) - v * dt
    g2 = GnssData(gnss.t - dt, earth.local_ne_to_lla(ne, lla_t[0]), std_ned=gnss.std_ned)
    ref = Navigator(kfgins_config()).run(imu, nav0_of(tr), gnss=gnss)
    mid = Navigator(kfgins_config()).run(imu, nav0_of(tr), gnss=g2)
    h_ref = rms(errors(ref.nav, tr)[0])
    h_mid = rms(errors(mid.nav, tr)[0])
    assert abs(h_mid - h_ref) < 0.02
    assert np.allclose(mid.updates.t, g2.t)


def test_open_loop_and_covariance_every_n_options(bench10):
    imu, gnss, tr = bench10
    closed = rms(errors(Navigator(kfgins_config()).run(imu, nav0_of(tr), gnss=gnss).nav, tr)[0])
    opened = rms(errors(Navigator(kfgins_config(closed_loop=False)).run(imu, nav0_of(tr), gnss=gnss).nav, tr)[0])
    every10 = rms(errors(Navigator(kfgins_config(cov_every=10)).run(imu, nav0_of(tr), gnss=gnss).nav, tr)[0])
    # a tactical-grade IMU over 10 minutes: feedforward still works, feedback is at least as good
    assert opened < 2.0
    assert closed <= opened + 0.05
    assert abs(every10 - closed) < 0.05


@pytest.mark.slow
def test_one_hour_matches_cpp_reference_within_two_percent(bench_dir, tmp_path):
    """FORMAT.md's reference run: KF-GINS, 21 states: 0.59 m / 1.72 m / 0.19 deg."""
    imu, gnss, tr = _generate(bench_dir, tmp_path, 3600)
    sol = Navigator(kfgins_config(scale_factors=True)).run(imu, nav0_of(tr), gnss=gnss)
    hor, dyaw, _ = errors(sol.nav, tr)
    assert rms(hor) <= 0.59 * 1.02
    assert hor.max() <= 1.72 * 1.02
    assert rms(dyaw) <= 0.19 * 1.02


# --------------------------------------------------------------------------------------
# full 3x3 covariance blocks (FilterConfig.output_cov_blocks)
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def turn_drive():
    """A 30 s simulated drive with a turn, MEMS IMU errors, 1 Hz GNSS position + velocity."""
    from terranav.core.imu import filter_noise, get_preset
    from terranav.sim import TrajectoryBuilder, corrupt_imu, ideal_imu, simulate_gnss

    b = TrajectoryBuilder(np.array([np.radians(45.0), np.radians(7.0), 250.0]), yaw0=0.5)
    b.accelerate(10.0, 5.0).turn(np.pi / 2, radius=40.0).cruise(10.0)
    traj = b.build()
    imu0, truth = ideal_imu(traj, 100.0)
    imu, _ = corrupt_imu(imu0, get_preset("mems"), seed=1)
    gnss = simulate_gnss(traj, 1.0, t_start=1.0, sigma_ned=np.array([1.0, 1.0, 2.0]), velocity=True,
                         vel_sigma=np.full(3, 0.1), seed=2).data
    cfg = FilterConfig(noise=filter_noise("mems"), smoother=True)
    return imu, gnss, truth, ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0]), cfg


def test_cov_blocks_off_by_default_and_identical_solution_when_on(turn_drive):
    from dataclasses import replace

    imu, gnss, truth, nav0, cfg = turn_drive
    s0 = Navigator(cfg).run(imu, nav0, gnss=gnss)
    s1 = Navigator(replace(cfg, output_cov_blocks=True)).run(imu, nav0, gnss=gnss)
    assert s0.cov_blocks is None and s0.smoothed_cov_blocks is None
    assert "cov_pos" not in s0.trajectory().extra
    assert np.array_equal(s0.nav, s1.nav) and np.array_equal(s0.std, s1.std)
    assert np.array_equal(s0.smoothed_nav, s1.smoothed_nav) and np.array_equal(s0.smoothed_std, s1.smoothed_std)
    N = len(imu.t)
    for blocks in (s1.cov_blocks, s1.smoothed_cov_blocks):
        assert blocks.shape == (N, 3, 3, 3)
        assert np.array_equal(blocks, np.swapaxes(blocks, 2, 3))
        assert np.linalg.eigvalsh(blocks).min() > 0.0
    # the forward blocks' diagonals are the sigmas squared (the sigmas are their square roots)
    assert np.allclose(np.einsum("kbii->kbi", s1.cov_blocks).reshape(N, 9), s1.std ** 2, rtol=1e-12, atol=0.0)
    # the smoother interpolates variances (blocks) where it interpolates sigmas: equal at the
    # nodes, within the sigma-vs-variance interpolation difference in between
    sd = np.sqrt(np.einsum("kbii->kbi", s1.smoothed_cov_blocks).reshape(N, 9))
    assert np.allclose(sd, s1.smoothed_std, rtol=0.05, atol=1e-9)
    # the attitude block is correlated (pitch-yaw up to 0.23 measured after the turn): the
    # blocks carry information the sigmas do not
    c = s1.cov_blocks[:, 2]
    rho = c[:, 1, 2] / np.sqrt(c[:, 1, 1] * c[:, 2, 2])
    assert np.max(np.abs(rho)) > 0.1


def test_nees_uses_the_full_blocks(turn_drive):
    from dataclasses import replace

    from terranav.analysis.evaluate import compare, nees

    imu, gnss, truth, nav0, cfg = turn_drive
    sol = Navigator(replace(cfg, output_cov_blocks=True)).run(imu, nav0, gnss=gnss)
    for smoothed in (False, True):
        es = compare(sol.trajectory(smoothed=smoothed), truth)
        assert sorted(es.cov) == ["att", "pos", "vel"]
        for blk, e in (("pos", es.ned), ("vel", es.vel), ("att", es.att_n)):
            P = es.cov[blk]
            want = np.einsum("ki,kij,kj->k", e, np.linalg.inv(P), e)
            got = nees(es, blk)
            assert np.allclose(got, want, rtol=1e-9)
            diag = nees(es, blk, diagonal=True)
            assert np.allclose(diag, np.sum((e / es.std[blk]) ** 2, axis=1), rtol=1e-9)
            assert not np.allclose(got, diag)
