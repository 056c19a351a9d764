"""Initial alignment and standstill detection (terranav.estimation.align): analytic leveling,
gyrocompassing against its error theory, GNSS-course and in-motion alignment on
simulated drives with known truth (errors vs reported sigmas over seeds), ZUPT/ZARU
events in the navigator, and the real datasets (KITTI 0042 self-initialized run,
comma2k19 moving start, Husky standstill)."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.estimation import align
from terranav.core import earth, ins, rotation
from terranav.analysis.evaluate import compare
from terranav.core.exceptions import InputError
from terranav.core.filter_config import FilterConfig
from terranav.core.imu import filter_noise, get_preset
from terranav.measurements import GNSS_POS, ZARU, ZUPT
from terranav.engine.navigator import Navigator
from terranav.sim import TrajectoryBuilder, corrupt_imu, ideal_imu, simulate_gnss
from terranav.core.types import ImuData

D2R = np.pi / 180.0
LAT = 45.0 * D2R
LEVER = np.array([0.5, 0.0, -1.0])


def att_error(al, truth):
    """phi (N, E, D) of the alignment against the truth at its epoch [rad]."""
    k = int(np.searchsorted(truth.t, al.t0_s - 1e-9))
    assert abs(truth.t[k] - al.t0_s) < 1e-6
    C_a = rotation.quat_to_dcm(al.nav0[6:10][None])[0]
    C_t = rotation.euler_to_dcm(truth.rpy[k][None])[0]
    return rotation.dcm_to_rotvec((C_a @ C_t.T)[None])[0], k


# --------------------------------------------------------------------------------------
# analytic
# --------------------------------------------------------------------------------------
def test_level_recovers_roll_and_pitch_exactly():
    for roll, pitch in ((0.0, 0.0), (3.0, -2.0), (-40.0, 25.0), (170.0, 10.0), (-91.3, -1.9)):
        C = rotation.euler_to_dcm(np.radians([[roll, pitch, 77.0]]))[0]
        f_b = C.T @ np.array([0.0, 0.0, -9.81])
        r, p = align.level(f_b)
        assert np.degrees([r, p]) == pytest.approx([roll, pitch], abs=1e-9)


def test_alignment_apply_sets_filter_initial_sigmas():
    al = align.Alignment(0.0, ins.nav_from([LAT, 0.1, 10.0], [0, 0, 0], [0, 0, 0.3]), np.array([1e-3, 2e-3, 3e-2]),
                         np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3]), "test")
    cfg = al.apply(FilterConfig(gate_probability=0.99))
    assert cfg.gate_probability == 0.99
    assert np.allclose(cfg.init_att_std, [1e-3, 2e-3, 3e-2]) and np.allclose(cfg.init_pos_std, [1, 2, 3])
    assert np.allclose(cfg.init_vel_std, [0.1, 0.2, 0.3])
    assert align.filter_init_std(al)["init_att_std"] == pytest.approx(cfg.init_att_std)
    assert al.t0 == 0.0 and al.to_dict()["rpy_deg"][2] == pytest.approx(0.3 / D2R)


def test_bad_input_is_reported():
    imu = ImuData(np.arange(10) * 0.01, np.zeros((10, 3)), np.tile([0, 0, -9.8], (10, 1)))
    with pytest.raises(InputError, match="GNSS"):
        align.initialize(imu, None)
    with pytest.raises(InputError, match="heading"):
        align.initialize(imu, None, heading="magnetometer")
    with pytest.raises(InputError, match="rate_hz"):
        align.standstill_events(imu, [(0.0, 0.05)], rate_hz=0.0)


# --------------------------------------------------------------------------------------
# gyrocompassing (high-grade IMU)
# --------------------------------------------------------------------------------------
def test_gyrocompass_navigation_grade_matches_theory():
    """1 h at rest, 45 deg N, "navigation" preset: the heading error is the gyro bias
    across the Earth rate, b_E / (W cos L) (0.017 deg at 1 sigma), plus the ARW term
    arw / sqrt(T) / (W cos L) (0.011 deg)."""
    traj = TrajectoryBuilder([LAT, 7.0 * D2R, 250.0], yaw0=60.0 * D2R, pitch0=2.0 * D2R).stand(3600.0).build()
    imu0, truth = ideal_imu(traj, 10.0)
    m = get_preset("navigation")
    w_n = np.array([earth.OMEGA_IE * np.cos(LAT), 0.0, -earth.OMEGA_IE * np.sin(LAT)])
    C = rotation.euler_to_dcm(truth.rpy[:1])[0]
    err, pred, sig = [], [], []
    for s in range(20):
        imu, e = corrupt_imu(imu0, m, seed=s)
        r, p, st, _ = align.static_leveling(imu, (0.0, 3600.0), accel_bias_sigma=m.accel_bias_total_sigma)
        yaw, sy = align.gyrocompass(imu, (0.0, 3600.0), LAT, r, p, gyro_bias_sigma=m.gyro_bias_total_sigma,
                                    tilt_sigma=st)
        err.append(rotation.wrap_angle(yaw - truth.rpy[0, 2]))
        # the error the drawn (mean) bias alone predicts
        C_h = rotation.euler_to_dcm(np.array([[r, p, 0.0]]))[0]
        w_h = C_h @ (C.T @ w_n + e.gyro_bias.mean(axis=0))
        pred.append(rotation.wrap_angle(np.arctan2(-w_h[1], w_h[0]) - truth.rpy[0, 2]))
        sig.append(sy)
    err, pred = np.array(err), np.array(pred)
    horiz = earth.OMEGA_IE * np.cos(LAT)
    bias_theory = m.gyro_bias_total_sigma / horiz
    arw_theory = m.gyro_arw / np.sqrt(3600.0) / horiz
    rms = float(np.sqrt(np.mean(err**2)))
    assert np.degrees(bias_theory) == pytest.approx(0.0170, abs=2e-4)
    # residual after removing the bias-predicted part: the ARW term
    assert 0.6 < np.sqrt(np.mean((err - pred) ** 2)) / arw_theory < 1.5
    assert np.corrcoef(err, pred)[0, 1] > 0.5
    assert 0.4 < rms / np.hypot(bias_theory, arw_theory) < 1.6
    assert 0.5 < rms / np.mean(sig) < 1.5
    # and the whole initialization picks gyrocompassing for this grade by itself
    g = simulate_gnss(traj, 1.0, sigma_ned=(1.0, 1.0, 2.0), seed=0).data
    al = align.initialize(imu, g, noise="navigation", standstill=[(0.0, 3600.0)])
    assert al.method == "static-level+gyrocompass"
    assert abs(att_error(al, truth)[0][2]) < 4 * al.std_att_rad[2]


# --------------------------------------------------------------------------------------
# simulated vehicles
# --------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def static_start():
    b = TrajectoryBuilder([LAT, 7.0 * D2R, 250.0], yaw0=130.0 * D2R, pitch0=1.0 * D2R)
    b.stand(20.0).accelerate(12.0, 8.0).cruise(5.0).turn(np.pi / 2, radius=40.0).cruise(10.0).stop(4.0, hold=10.0)
    b.accelerate(10.0, 6.0).cruise(10.0)
    traj = b.build()
    imu0, truth = ideal_imu(traj, 100.0)
    return traj, imu0, truth


@pytest.fixture(scope="module")
def moving_start():
    b = TrajectoryBuilder([49.0 * D2R, 8.5 * D2R, 120.0], yaw0=130.0 * D2R, speed0=10.0)
    b.turn(113.0 * D2R, radius=25.0, bank=2.0 * D2R).accelerate(20.0, 10.0).cruise(20.0)
    b.turn(-np.pi / 2, radius=80.0).cruise(30.0).turn(np.pi / 3, radius=60.0).cruise(20.0)
    traj = b.build()
    imu0, truth = ideal_imu(traj, 100.0)
    return traj, imu0, truth


def test_detect_standstill_finds_the_stops(static_start):
    traj, imu0, truth = static_start
    imu, _ = corrupt_imu(imu0, get_preset("mems"), seed=3)
    g = simulate_gnss(traj, 1.0, sigma_ned=(3.0, 3.0, 5.0), seed=4).data
    iv = align.detect_standstill(imu, gnss=g)
    stands = [(traj.boundaries[i], traj.boundaries[i + 1]) for i, s in enumerate(traj.segments) if s.kind == "stand"]
    assert len(iv) == len(stands) == 2
    for (a, b), (ta, tb) in zip(iv, stands):
        assert ta - 1e-9 <= a <= ta + 0.6 and tb - 0.6 <= b <= tb + 0.15, (a, b, ta, tb)
        # the motion just outside is slow (raised-cosine start), so 0.15 s of overlap is 1 mm/s
        assert np.all(truth.extra["speed"][(truth.t >= a) & (truth.t <= b)] < 0.01)
    # a smooth simulated cruise has no vibration: without the GNSS veto it looks static
    assert len(align.detect_standstill(imu)) > len(iv)


def test_static_alignment_with_gnss_course_consistent(static_start):
    traj, imu0, truth = static_start
    z = []
    for s in range(15):
        imu, _ = corrupt_imu(imu0, get_preset("mems"), seed=s)
        g = simulate_gnss(traj, 1.0, sigma_ned=(3.0, 3.0, 5.0), velocity=True, vel_sigma=(0.1, 0.1, 0.1),
                          lever_arm_b=LEVER, seed=100 + s).data
        al = align.initialize(imu, g, lever_arm_b=LEVER, noise="mems")
        assert al.method == "static-level+gnss-course"
        assert al.info["standstill"][0][0] == pytest.approx(0.0)
        phi, k = att_error(al, truth)
        z.append(phi / al.std_att_rad)
        e_p = earth.lla_to_local_ne(al.nav0[:3], truth.lla[k])
        assert np.all(np.abs(e_p) < 4 * al.std_pos_m + 0.05)
        assert np.allclose(al.nav0[3:6], 0.0)
    z = np.array(z)
    rms = np.sqrt(np.mean(z**2, axis=0))
    assert np.all(rms < 1.6) and np.all(np.abs(z) < 4.0), z


@pytest.mark.parametrize("velocity", [False, True])
def test_in_motion_fit_errors_match_sigmas(moving_start, velocity):
    """Moving start in a 113 deg turn (the KITTI 0042 situation): 10 s of 1 Hz fixes."""
    traj, imu0, truth = moving_start
    z, zv = [], []
    for s in range(15):
        imu, _ = corrupt_imu(imu0, get_preset("mems"), seed=s)
        g = simulate_gnss(traj, 1.0, sigma_ned=(3.0, 3.0, 5.0), velocity=velocity, vel_sigma=(0.1, 0.1, 0.1),
                          lever_arm_b=LEVER, seed=200 + s).data
        al = align.initialize(imu, g, lever_arm_b=LEVER, noise="mems")
        assert al.method == "in-motion-fit" and al.info["standstill"] == []
        phi, k = att_error(al, truth)
        z.append(phi / al.std_att_rad)
        zv.append((al.nav0[3:6] - truth.v_n[k]) / al.std_vel_mps)
    z, zv = np.array(z), np.array(zv)
    rms = np.sqrt(np.mean(z**2, axis=0))
    assert np.all(rms < 1.6) and np.all(np.abs(z) < 4.0), z
    assert np.all(np.sqrt(np.mean(zv**2, axis=0)) < 1.8), zv
    if not velocity:
        assert np.degrees(np.sqrt(np.mean((z * al.std_att_rad) ** 2, axis=0)))[2] < 5.0


def test_self_initialized_filter_converges(moving_start):
    """The filter started from the in-motion alignment ends up as accurate as one started
    from the truth, on the same data, once a turn has made the heading observable
    (45 s after the alignment epoch; the turn is at 40-52 s)."""
    traj, imu0, truth = moving_start
    imu, _ = corrupt_imu(imu0, get_preset("mems"), seed=7)
    g = simulate_gnss(traj, 1.0, sigma_ned=(3.0, 3.0, 5.0), lever_arm_b=LEVER, seed=8).data
    cfg = FilterConfig(noise=filter_noise("mems"), lever_arm_gnss_b=LEVER, gnss_sigma_ned=np.array([3.0, 3.0, 5.0]))
    al = align.initialize(imu, g, config=cfg)
    sol = Navigator(al.apply(cfg)).run(imu.slice_time(al.t0_s), al.nav0, gnss=g, gnss_mask=al.gnss_mask(g))
    u = sol.updates
    assert u.t[0] > al.t0_s and np.all(u.accepted[u.kind == GNSS_POS])
    k = int(np.searchsorted(truth.t, al.t0_s))
    ref = Navigator(cfg).run(imu.slice_time(al.t0_s), ins.nav_from(truth.lla[k], truth.v_n[k], truth.rpy[k]), gnss=g,
                             gnss_mask=al.gnss_mask(g))
    out = []
    for s in (sol, ref):
        es = compare(s.trajectory(), truth)
        late = es.t > al.t0_s + 45
        out.append((np.sqrt(np.mean(es.e_h[late] ** 2)), np.degrees(np.sqrt(np.mean(es.att[late, 2] ** 2)))))
    assert out[0][0] < out[1][0] + 0.3 and out[0][1] < out[1][1] + 0.3, out


def test_standstill_events_feed_zupt_and_zaru(static_start):
    traj, imu0, truth = static_start
    imu, err = corrupt_imu(imu0, get_preset("tactical"), seed=5)
    g = simulate_gnss(traj, 1.0, sigma_ned=(1.0, 1.0, 2.0), velocity=True, seed=6).data
    iv = align.detect_standstill(imu, gnss=g)
    ev = align.standstill_events(imu, iv, rate_hz=10.0, zupt_sigma=0.01)
    assert [int(b[1][0]) for b in ev] == [ZUPT, ZARU, ZUPT, ZARU]
    n_expected = sum(len(np.arange(*np.searchsorted(imu.t, [a, b]), 10)) for a, b in iv)
    assert abs(sum(len(b[0]) for b in ev[::2]) - n_expected) <= 2 * len(iv)
    # the ZARU sigma is the measured rate scatter: tactical ARW 0.005 deg/sqrt(h) at 100 Hz
    assert ev[1][2][0, 0] == pytest.approx(get_preset("tactical").gyro_arw / np.sqrt(0.01), rel=0.15)
    al = align.initialize(imu, g, noise="tactical", heading="gnss")
    cfg = al.apply(FilterConfig(noise=filter_noise("tactical"), gnss_sigma_ned=np.array([1.0, 1.0, 2.0])))
    sol = Navigator(cfg).run(imu.slice_time(al.t0_s), al.nav0, gnss=g, gnss_mask=al.gnss_mask(g), extra_events=ev)
    c = sol.info["updates"]
    assert c["zupt"]["accepted"] > 100 and c["zaru"]["accepted"] > 100
    still = (sol.t > iv[0][0]) & (sol.t < iv[0][1])
    assert np.max(np.abs(sol.nav[still, 3:6])) < 0.02


# --------------------------------------------------------------------------------------
# real data
# --------------------------------------------------------------------------------------
@pytest.mark.slow
def test_kitti_0042_self_initialized(shared_data):
    """No standstill (10 m/s inside a turn at the first sample): in-motion fit over the
    first 10 s of simulated 1 Hz, 3 m fixes, then the filter; scored from the alignment
    epoch (10.85 s) against the OXTS solution, next to the reference-initialized run.
    Measured: self 1.94 m / 1.45 deg forward, 0.80 m / 0.50 deg smoothed; reference
    init 1.71 m / 0.75 deg, 0.76 m / 0.53 deg (scored from 10 s)."""
    from terranav.io import kitti
    from terranav.experiments.kitti import kitti_filter_config

    k = kitti.read_oxts(shared_data("kitti_raw_2011_10_03_drive_0042_extract"))
    imu, ref = k.imu, k.reference
    gnss = kitti.simulate_gnss(ref, 1.0, 3.0, 5.0, seed=0)
    assert align.detect_standstill(imu) == [] and align.detect_standstill(imu, gnss=gnss) == []
    cfg = kitti_filter_config("gnss-ins", 3.0, smoother=True)
    al = align.initialize(imu, gnss, config=cfg)
    assert al.method == "in-motion-fit"
    phi, _ = att_error(al, ref)
    assert np.all(np.abs(phi) < 3.0 * al.std_att_rad + 0.5 * D2R), np.degrees(phi)
    sol = Navigator(al.apply(cfg)).run(imu.slice_time(al.t0_s), al.nav0, gnss=gnss, gnss_mask=al.gnss_mask(gnss))
    out = {}
    for sm in (False, True):
        es = compare(sol.trajectory(smoothed=sm), ref)
        m = es.t >= imu.t[0] + 10.0
        out[sm] = (np.sqrt(np.mean(es.e_h[m] ** 2)), np.degrees(np.sqrt(np.mean(es.att[m, 2] ** 2))))
    assert out[False][0] < 2.3 and out[False][1] < 2.0, out
    assert out[True][0] < 1.0 and out[True][1] < 0.7, out


def test_comma2k19_moving_start(shared_data):
    """The segment starts at 7.8 m/s: no standstill; the in-motion fit with the 10 Hz
    u-blox fixes agrees with the camera pose (which is mounted about 1 deg differently
    from the IMU, PROVENANCE) within 1.5 deg."""
    from terranav.io import comma2k19

    seg = comma2k19.load_segment(shared_data("comma2k19_example_segment"))
    imu, gnss, ref = seg.imu, seg.gnss, seg.reference
    assert align.detect_standstill(imu) == [] and align.detect_standstill(imu, gnss=gnss) == []
    al = align.initialize(imu, gnss, noise="mems")
    assert al.method == "in-motion-fit"
    j = int(np.searchsorted(ref.t, al.t0_s))
    d = np.degrees(rotation.wrap_angle(al.rpy - ref.rpy[j]))
    assert np.all(np.abs(d) < 1.5), d
    assert np.hypot(*(al.nav0[3:5] - ref.v_n[j, :2])) < 0.5


def test_husky_standstill_and_leveling(shared_data):
    """The Husky stands still at 236.4-247.0 s (wheel odometry); the leveling there agrees
    with the IMU's own orientation output (its up axis) within 1 deg."""
    folder = shared_data("robot_localization_husky_test1")
    d = np.genfromtxt(folder / "imu.csv", delimiter=",", names=True)
    t = d["t_header_s"] - d["t_header_s"][0]
    imu = ImuData(t, np.c_[d["w_x_radps"], d["w_y_radps"], d["w_z_radps"]],
                  np.c_[d["a_x_mps2"], d["a_y_mps2"], d["a_z_mps2"]], kind="rate", source=str(folder / "imu.csv"))
    iv = align.detect_standstill(imu)
    assert len(iv) == 1
    a, b = iv[0]
    assert 236.4 <= a and b <= 247.0 and b - a > 6.0, iv
    _, _, s_tilt, f = align.static_leveling(imu, iv[0])
    k = (t >= a) & (t <= b)
    q = np.c_[d["q_w"], d["q_x"], d["q_y"], d["q_z"]][k].mean(axis=0)
    up_imu = rotation.quat_to_dcm((q / np.linalg.norm(q))[None])[0].T @ np.array([0.0, 0.0, 1.0])
    assert np.degrees(np.arccos(up_imu @ f / np.linalg.norm(f))) < 1.0
    assert s_tilt < 1e-3
