"""Navigating without GNSS (issue #19): the initial heading from the first seconds of GNSS
course, the drift figures of a run without GNSS (terranav.estimation.local_start), and the
shipped Husky example run through the pipeline with the GPS only scoring it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from terranav.core import earth
from terranav.core.imu import IMU_PRESETS
from terranav.core.types import Trajectory
from terranav.estimation.local_start import (anchor_to_reference, drift_metrics, heading_from_course,
                                             level_at_start, velocity_attitude_cov)
from terranav.sim.gnss import simulate_gnss
from terranav.sim.imu import corrupt_imu, ideal_imu
from terranav.sim.odometer import simulate_odometer
from terranav.sim.trajectory import TrajectoryBuilder

from conftest import REPO

D2R = math.pi / 180.0
LLA0 = np.array([42.37 * D2R, -71.15 * D2R, 10.0])


def _loop(n=200, radius=20.0):
    a = np.linspace(0.0, 1.9 * np.pi, n)
    ned = np.c_[radius * np.sin(a), radius * (1 - np.cos(a)), np.zeros(n)]
    return a, ned


def _traj(t, ned, yaw=None, std_h=None):
    lla = earth.ned_to_lla(ned, LLA0)
    rpy = np.zeros((len(t), 3))
    if yaw is not None:
        rpy[:, 2] = yaw
    tr = Trajectory(np.asarray(t, float), lla, np.zeros((len(t), 3)), rpy)
    if std_h is not None:
        tr.std = {"pos_ned": np.tile([std_h, std_h, 1.0], (len(t), 1))}
    return tr


def test_drift_metrics_of_a_rotated_loop():
    """A loop and the same loop rotated by 10 deg about its start: the shape error (after
    aligning start and heading) is 0 with the rotation found, the end error is the chord
    between the two end points, the distance the loop's length."""
    a, ned = _loop()
    t = np.arange(len(a)) * 1.0
    ref = _traj(t, ned)
    th = 10 * D2R
    R = np.array([[math.cos(th), -math.sin(th), 0], [math.sin(th), math.cos(th), 0], [0, 0, 1]])
    sol = _traj(t, ned @ R.T, std_h=2.0)
    d = drift_metrics(sol, ref)
    end = ned[-1, :2]
    assert d["end_error_m"] == pytest.approx(2 * np.linalg.norm(end) * math.sin(th / 2), rel=1e-3)
    assert d["distance_m"] == pytest.approx(np.sum(np.hypot(*np.diff(ned[:, :2], axis=0).T)), rel=1e-3)
    assert d["shape_rms_m"] < 1e-3
    assert abs(d["shape_rotation_deg"]) == pytest.approx(10.0, abs=1e-3)
    assert d["end_sigma_m"] == pytest.approx(2.0 * math.sqrt(2.0))
    assert d["end_error_pct"] == pytest.approx(100 * d["end_error_m"] / d["distance_m"])


def test_anchor_to_reference_keeps_the_local_offsets():
    """A local run about an arbitrary origin (lat 45, lon 0) put on the reference's start: its
    offsets from the start are kept (to mm over 40 m) and its start is the reference's."""
    a, ned = _loop()
    t = np.arange(len(a)) * 1.0
    ref = _traj(t, ned)
    origin = np.array([45 * D2R, 0.0, 0.0])
    local = Trajectory(t, earth.ned_to_lla(ned, origin), np.zeros((len(t), 3)), np.zeros((len(t), 3)))
    moved = anchor_to_reference(local, origin, ref)
    np.testing.assert_allclose(earth.lla_to_ned(moved.lla, ref.lla[0]), ned, atol=2e-3)


def test_velocity_attitude_cov_is_that_of_the_rotated_velocity():
    """The initial [dv_n, phi] covariance of v_n = C_bn v_b against sampling: draw phi and dv_b,
    form the INS velocity with C_bn_ins = (I - [phi x]) C_bn (core/errors.py), and compare the
    sample covariance of (v_ins - v_true, phi) with the linearised one."""
    from terranav.core.rotation import euler_to_dcm, rotvec_to_dcm

    rng = np.random.default_rng(4)
    C = euler_to_dcm(np.array([0.02, -0.03, 0.7]))
    v_b = np.array([2.0, 0.0, 0.0])
    att = np.array([0.01, 0.01, 0.05])
    vb_std = np.array([0.05, 0.02, 0.02])
    P = velocity_attitude_cov(C @ v_b, C, att, vb_std)
    phi = rng.standard_normal((20000, 3)) * att
    dvb = rng.standard_normal((20000, 3)) * vb_std
    dv = np.array([rotvec_to_dcm(-p) @ C @ (v_b + d) for p, d in zip(phi, dvb)]) - C @ v_b
    S = np.cov(np.c_[dv, phi].T)
    sig = np.sqrt(np.diag(P))
    np.testing.assert_allclose(S / np.outer(sig, sig), P / np.outer(sig, sig), atol=0.03)
    # the heading sigma rotates the horizontal velocity: speed x heading sigma across it
    assert np.sqrt(P[0, 0] + P[1, 1]) == pytest.approx(np.hypot(2.0 * 0.05, 0.05), rel=0.05)


@pytest.mark.slow
def test_heading_sigma_holds_without_heading_information():
    """50 Monte Carlo runs of a straight 2 m/s drive (MEMS IMU, odometer + NHC, no GNSS) with a
    heading error drawn from its 10 deg sigma: with the correlated initial velocity-attitude
    covariance and the heading nullspace kept through the closed-loop corrections, the stated
    heading sigma stays at 10 deg and the heading NEES stays at that of the draws (measured
    9.97 deg and 0.81 at 40 s, benchmarks/no_gnss_table.py); without the cross term the sigma
    drops at once to the linear floor (7.2 deg) and the NEES is too high (1.6)."""
    import sys

    sys.path.insert(0, str(REPO / "tests"))
    from _sim_drives import straight_heading_runs

    ok = straight_heading_runs(50, correlated=True, yaw_nullspace_reset=True)
    nees = np.mean((ok["err"] / ok["std"]) ** 2, axis=0)
    nees0 = nees[0]
    assert np.all(ok["std"] > 0.97 * 10.0 * D2R)
    # chi-square with 50 dof: 0.63 .. 1.43 at 99 %; and no drift from the draws' own value
    assert np.all((nees > 0.63) & (nees < 1.43)), nees
    assert np.all(np.abs(nees - nees0) < 0.1), nees
    diag = straight_heading_runs(50, correlated=False)
    assert np.all(diag["std"][:, 1:] < 0.75 * 10.0 * D2R)
    assert np.mean((diag["err"][:, -1] / diag["std"][:, -1]) ** 2) > 1.4


def test_yaw_nullspace_projection_removes_only_the_heading_direction():
    """The measurement condition of the observability-constrained filter
    (engine.filter_kernel.yaw_nullspace_project_s): after the projection ``H N = 0`` for the
    heading direction ``N = (dv = [v_n x] e_D, phi = e_D)`` at the INS velocity; the
    odometer/NHC rows (built by the sensor at that velocity) already satisfy it and are not
    changed; a zero-velocity row gets the heading column ``-[v_n x] e_D / (1 + |v|^2)``."""
    from terranav.core.errors import StateLayout
    from terranav.engine.filter_kernel import yaw_nullspace_project_s
    from terranav.engine.kernel_layout import FO_LEVER_ODO, FOPTS_SIZE
    from terranav.sensors.odometer import example_row, vehicle_velocity_s
    from terranav.core.rotation import euler_to_dcm

    lay = StateLayout(odometer_scale=True, mounting=True)
    la = lay.to_array()
    n = lay.n
    nav = np.zeros(10)
    nav[0] = 0.7
    nav[3:6] = [0.8, -0.5, 0.02]
    nav[6] = 1.0
    N = np.zeros(n)
    N[lay.V_ID:lay.V_ID + 2] = [nav[4], -nav[3]]
    N[lay.PHI_ID + 2] = 1.0
    rng = np.random.default_rng(3)
    H = rng.standard_normal((3, n))
    Hp = H.copy()
    yaw_nullspace_project_s(Hp, nav, la)
    assert np.abs(Hp @ N).max() < 1e-12
    # the change is along N only (minimal): H - Hp = (H N) N^T / |N|^2
    assert np.allclose(H - Hp, np.outer(H @ N, N) / (N @ N), atol=1e-12)
    # an odometer row with NHC at the same velocity: H N = 0 already, unchanged
    C = euler_to_dcm(np.array([0.01, -0.02, math.atan2(nav[4], nav[3]) + 0.05]))
    est = np.zeros(n)
    fopts = np.zeros(FOPTS_SIZE)
    fopts[FO_LEVER_ODO:FO_LEVER_ODO + 3] = [0.0, -0.3, 0.52]
    y, Ho, R = np.zeros(3), np.zeros((3, n)), np.zeros((3, 3))
    m = vehicle_velocity_s(np.bool_(True), example_row(), nav, est, la, C, np.array([0.01, 0.0, 0.2]), fopts,
                           y, Ho, R)
    assert m == 3
    Hq = Ho.copy()
    yaw_nullspace_project_s(Hq, nav, la)
    assert np.abs(Ho @ N).max() < 1e-12 and np.allclose(Hq, Ho, atol=1e-12)
    # a ZUPT row (H = [0 I 0]) at a creeping INS velocity
    Hz = np.zeros((3, n))
    Hz[:, lay.V_ID:lay.V_ID + 3] = np.eye(3)
    yaw_nullspace_project_s(Hz, nav, la)
    nv = N[lay.V_ID:lay.V_ID + 3]
    assert np.allclose(Hz[:, lay.PHI_ID + 2], -nv / (N @ N), atol=1e-12)


@pytest.mark.slow
def test_heading_sigma_holds_in_a_stop_and_go_drive():
    """30 Monte Carlo runs of a 3-minute stop-and-go drive at 1 m/s at 45 deg latitude (90 deg
    turns, 6 s stops with ZUPT/ZARU, MEMS IMU, wheel encoders, no GNSS), heading error drawn
    from its 10 deg sigma: the plain filter's heading sigma shrinks at the stops (measured 3.5
    deg against an RMS error of 9.7 deg at 180 s, NEES 8.2: the Husky's failure with known
    truth); with
    filter.yaw_nullspace_reset (corrections, ZUPT/ZARU rows and the Earth-rate coupling kept
    out of the heading) the sigma stays at 10 deg and the NEES at the draws' 0.81
    (benchmarks/no_gnss_table.py)."""
    import sys

    sys.path.insert(0, str(REPO / "tests"))
    from _sim_drives import straight_heading_runs

    kw = dict(stops=True, duration_s=181.0, speed_mps=1.0, zupt=True, lat_deg=45.0)
    oc = straight_heading_runs(30, yaw_nullspace_reset=True, **kw)
    nees = np.mean((oc["err"] / oc["std"]) ** 2, axis=0)
    assert oc["t"][-1] == 180.0
    assert np.all(oc["std"] > 0.99 * 10.0 * D2R)
    # chi-square with 30 dof, 99 %: 0.50 .. 1.70; and no drift from the draws' own value
    assert np.all((nees > 0.50) & (nees < 1.70)), nees
    assert np.all(np.abs(nees - nees[0]) < 0.05), nees
    plain = straight_heading_runs(30, yaw_nullspace_reset=False, **kw)
    nees_p = np.mean((plain["err"] / plain["std"]) ** 2, axis=0)
    assert np.mean(plain["std"][:, -1]) < 0.5 * 10.0 * D2R
    assert nees_p[-1] > 4.0, nees_p


@pytest.mark.parametrize("turn", [0.0, 0.6])
def test_heading_from_course_within_its_sigma(turn):
    """A robot at 1 m/s (turning 0 or 0.6 rad in the 10 s window): the heading at the start
    from the GNSS chord and the dead-reckoned chord is within 3 of its stated sigmas over 20
    noise draws, and the sigmas are those of a chord between two fixes."""
    yaw0 = 0.7
    b = TrajectoryBuilder(LLA0, yaw0=yaw0, speed0=1.0)
    b = b.turn(turn, radius=10.0 / max(turn, 1e-9)) if turn else b.cruise(10.0)
    traj = b.cruise(10.0).build()
    imu0, truth = ideal_imu(traj, 100.0)
    z = []
    for seed in range(20):
        imu, _ = corrupt_imu(imu0, IMU_PRESETS["mems"], seed=seed)
        odo = simulate_odometer(traj, 10.0, speed_noise_std=0.02, seed=100 + seed).data
        g = simulate_gnss(traj, 2.5, sigma_ned=(1.0, 1.0, 2.0), seed=200 + seed).data
        lev = level_at_start(imu, odo)
        h, s, note = heading_from_course(imu, odo, g, window_s=10.0, roll=lev["roll"], pitch=lev["pitch"])
        err = (h - truth.rpy[0, 2] + math.pi) % (2 * math.pi) - math.pi
        z.append(err / s)
        assert "no GNSS in the filter" in note
    z = np.array(z)
    # chord ~10 m, sigma sqrt(2) * 1 m across: about 8 deg, times max(1, sqrt(chi2/dof)) of the
    # track fit, whose chi2/dof (46 dof) scatters by sqrt(2/46) about 1 with the stated sigma right
    assert 6 * D2R < s < 10 * D2R * math.sqrt(1.0 + 3.0 * math.sqrt(2.0 / 46.0))
    assert np.all(np.abs(z) < 3.0), z
    assert 0.4 < np.sqrt(np.mean(z ** 2)) < 1.6, z


@pytest.mark.parametrize("turn", [0.0, 0.6])
def test_heading_sigma_from_the_fixes_scatter_when_the_stated_sigma_is_too_small(turn):
    """Fixes with 2 m white noise that report 0.9 m (as the Husky's /fix; a robot at 2 m/s, turning 0
    or 0.6 rad in the 10 s window): the chord sigma from
    the stated sigmas is 2.2 times too small; scaled by the track fit's chi-square per degree of
    freedom, the stated heading sigma matches the spread of the actual heading error over 60
    noise draws (NEES about 1), and it is never below the one from the stated sigmas."""
    from terranav.estimation.local_start import course_track_fit

    yaw0 = -0.6
    b = TrajectoryBuilder(LLA0, yaw0=yaw0, speed0=2.0)
    b = b.turn(turn, radius=20.0 / max(turn, 1e-9)) if turn else b.cruise(10.0)
    traj = b.cruise(10.0).build()
    imu0, truth = ideal_imu(traj, 100.0)
    err, std = [], []
    for seed in range(60):
        imu, _ = corrupt_imu(imu0, IMU_PRESETS["mems"], seed=seed)
        odo = simulate_odometer(traj, 10.0, speed_noise_std=0.02, seed=100 + seed).data
        g = simulate_gnss(traj, 2.5, sigma_ned=(2.0, 2.0, 4.0), report_std=(0.9, 0.9, 1.8), seed=300 + seed).data
        lev = level_at_start(imu, odo)
        h, s, note = heading_from_course(imu, odo, g, window_s=10.0, roll=lev["roll"], pitch=lev["pitch"])
        err.append((h - truth.rpy[0, 2] + math.pi) % (2 * math.pi) - math.pi)
        std.append(s)
        assert "chi2/dof" in note
    err, std = np.array(err), np.array(std)
    # chord ~20 m (2 m/s): from the stated 0.9 m the sigma would be atan(sqrt(2) 0.9 / 20) = 3.6 deg
    chord = 20.0 * (math.sin(turn / 2) / (turn / 2) if turn else 1.0)
    s_stated = math.atan2(math.sqrt(2.0) * 0.9, chord)
    assert np.all(std >= 0.999 * s_stated)
    nees = float(np.mean((err / std) ** 2))
    assert 0.7 < nees < 1.4, nees
    # the spread of the actual error is that of 2 m fixes, and the stated sigma follows it
    assert np.std(err) > 1.6 * s_stated
    assert 0.8 < np.sqrt(np.mean(std ** 2)) / np.sqrt(np.mean(err ** 2)) < 1.25
    # the fit itself: fixes with the stated sigma right give chi2/dof ~ 1, 2.2x too small ~ 4.9
    rng = np.random.default_rng(5)
    p_dr = np.c_[np.linspace(0, 10, 25), np.zeros(25)]
    rot = np.exp(1j * 0.3) * (p_dr[:, 0] + 1j * p_dr[:, 1]) + (3.0 - 2.0j)
    p_true = np.c_[rot.real, rot.imag]
    chi = [course_track_fit(p_true + rng.normal(0.0, sd, (25, 2)), p_dr, np.full(25, 0.9))["chi2_dof"]
           for sd in (0.9, 2.0) for _ in range(200)]
    assert np.mean(chi[:200]) == pytest.approx(1.0, abs=0.05)
    assert np.mean(chi[200:]) == pytest.approx((2.0 / 0.9) ** 2, rel=0.05)
    fit = course_track_fit(p_true, p_dr, np.full(25, 0.9))
    assert fit["rotation_rad"] == pytest.approx(0.3) and fit["scale"] == pytest.approx(1.0)


def test_heading_from_course_refuses_a_robot_that_barely_moves():
    traj = TrajectoryBuilder(LLA0, yaw0=0.0, speed0=0.0).cruise(4.0).accelerate(0.3, accel=0.1).cruise(4).build()
    imu, _ = ideal_imu(traj, 100.0)
    odo = simulate_odometer(traj, 10.0, seed=1).data
    g = simulate_gnss(traj, 2.5, sigma_ned=(1.0, 1.0, 2.0), seed=2).data
    from terranav.core.exceptions import ConfigError

    with pytest.raises(ConfigError, match="too little for a heading"):
        heading_from_course(imu, odo, g, window_s=10.0, roll=0.0, pitch=0.0)


# ----------------------------------------------------------------------------- the Husky
@pytest.fixture(scope="module")
def husky_runs(tmp_path_factory):
    from conftest import DATA, require_path
    from terranav.config import load_config
    from terranav.pipeline import run_config

    require_path(DATA / "robot_localization_husky_test1" / "original" / "test1.bag")
    out = {}
    for name in ("husky_no_gps", "husky_no_gps_unknown_heading"):
        cfg = load_config(REPO / "examples" / f"{name}.toml")
        cfg = cfg.model_copy(update={"output": cfg.output.model_copy(update={"report": False})})
        out[name] = run_config(cfg, tmp_path_factory.mktemp(name))
    return out


@pytest.mark.slow
def test_husky_without_gnss_end_error_within_5_percent(husky_runs):
    """The shipped example: GPS withheld from the filter from the first sample, heading from its
    first 10 s of course; the end point within 5 % of the loop's length (measured 3.34 %), and
    the heading sigma no longer collapses without heading information (held at its initial
    8.9 deg; it fell to 2.1 deg in 10 s and 0.9 deg at the end before
    filter.yaw_nullspace_reset)."""
    res = husky_runs["husky_no_gps"]
    m = res.metrics
    assert m["updates"].get("gnss_pos") is None and m["gnss_fixes_used"] == 0
    assert "no GNSS in the filter" in m["init_heading_from"]
    d = m["drift"]
    assert 380.0 < d["distance_m"] < 410.0
    assert d["end_error_pct"] <= 5.0
    s_yaw = res.solution.std["att"][:, 2]
    assert s_yaw.min() > 0.99 * s_yaw[0] and s_yaw[0] > 5.0 * D2R
    # the loop's shape after aligning start and heading (RMS) is a finite, reported figure
    assert 0.0 < d["shape_rms_m"] < 0.1 * d["distance_m"]
    # the local and odom columns start at 0 and the solution.csv keeps the local origin
    tr = res.solution
    assert abs(tr.extra["x_odom_m"][0]) < 0.05 and abs(tr.extra["y_odom_m"][0]) < 0.05


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue #19: the stated 1-sigma does not cover the end error without GNSS "
                   "(measured 13.19 m against 1.74 m with filter.yaw_nullspace_reset). The odometer scale runs to "
                   "+26.5 % +- 0.7 % (GPS distance: -0.2 %); it is observable from the accelerometers (in simulation "
                   "-2.94 % +- 0.22 % against a true -2.91 %), so the +26.5 % absorbs an INS/odometer mismatch of this "
                   "data: with the scale a consider state (odometer.scale_consider) the end error is 48.46 m (sigma "
                   "6.82 m) with its 10 % prior, 19.69 m (2.41 m) with 2 %. The course heading's fit scatter (chi2/dof "
                   "0.05 over the first 10 s) does not reveal the fixes' ~2 m errors, correlated over seconds, so its "
                   "sigma stays 8.9 deg against the loop's 18 deg rotation; see docs/no-gnss.md")
def test_husky_without_gnss_sigma_covers_the_end_error(husky_runs):
    d = husky_runs["husky_no_gps"].metrics["drift"]
    assert d["end_error_m"] <= 3.0 * d["end_sigma_m"]


@pytest.mark.slow
def test_husky_unknown_heading_is_reported(husky_runs):
    """Heading unknown (0 with the sigma of a uniform heading): the run is scored in the GPS's
    east-north frame; its figures are reported (docs/no-gnss.md), the start heading sigma is
    the uniform one."""
    m = husky_runs["husky_no_gps_unknown_heading"].metrics
    assert m["init_heading_std_deg"] == pytest.approx(104.0)
    d = m["drift"]
    assert np.isfinite(d["end_error_m"]) and np.isfinite(d["end_sigma_m"]) and d["end_sigma_m"] > 0
    # a large sigma is the right answer: the heading sigma holds at that of a uniform heading and
    # the stated end sigma covers the end error (measured 139.6 m against 272.0 m; without
    # filter.yaw_nullspace_reset 19.7 m against a stated 0.87 m)
    s_yaw = husky_runs["husky_no_gps_unknown_heading"].solution.std["att"][:, 2]
    assert s_yaw.min() > 0.99 * 104.0 * D2R
    assert d["end_error_m"] <= d["end_sigma_m"]


# ----------------------------------------------------------------------------- indoor robot
@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_indoor_robot_zupt_zaru_help_and_bias_within_3_sigma(seed):
    """A simulated indoor robot (10 min at 1 m/s, a 90 deg turn between 8 s legs, a 6 s stop
    after every second leg; MEMS IMU with a 20 deg/h turn-on gyro bias; wheel encoders): ZUPT/ZARU at the stops lower the drift and the
    z-gyro bias sigma, and the bias estimate is within 3 sigma of the truth (measured by
    benchmarks/no_gnss_table.py, seed 0: end error 0.49 m with against 5.46 m without; bias
    18.4 against 10.2 deg/h true, sigma 11.3)."""
    import sys

    sys.path.insert(0, str(REPO / "tests"))
    from _sim_drives import indoor_runs

    r = indoor_runs(seed)
    on, off = r[True], r[False]
    assert on["updates"]["zupt"]["accepted"] > 100 and on["updates"]["zaru"]["accepted"] > 100
    assert "zupt" not in off["updates"]
    assert on["end_error_m"] < off["end_error_m"]
    assert on["horizontal_rmse_m"] < off["horizontal_rmse_m"]
    assert on["bg_z_sigma_dph"] < 0.7 * off["bg_z_sigma_dph"]
    assert abs(on["bg_z_est_dph"] - on["bg_z_true_dph"]) < 3.0 * on["bg_z_sigma_dph"]
    # the stated position sigma covers the end error (3 sigma) with the stops used
    assert on["end_error_m"] < 3.0 * on["end_sigma_m"]


IMU_COLUMNS = {"t": "time", **{f"{q}_{a}": f"{q}{a}" for q in ("gyro", "accel") for a in "xyz"}}


def test_config_refuses_inconsistent_start_keys(tmp_path):
    from terranav.config import parse_config
    from terranav.core.exceptions import ConfigError

    base = {"run": {"mode": "ins-odo", "init": "local"}, "imu": {"preset": "mems"},
            "inputs": {"imu": {"format": "table", "path": "imu.csv", "table": {"columns": IMU_COLUMNS}},
                       "odometer": {"format": "table", "path": "odo.csv",
                                    "table": {"columns": {"t": "time", "speed": "speed"}}}}}
    for run, msg in (({"init": "reference", "init_heading_from": "gnss"}, "init_heading_from is for init"),
                     ({"init_heading_from": "gnss", "init_heading_deg": 10.0}, "not both"),
                     ({"init_heading_from": "gnss"}, "needs \\[inputs.gnss\\]"),
                     ({"init": "given", "init_position_from": "reference"}, "needs \\[inputs.reference\\]"),
                     ({"init_position_from": "reference"}, "init_position_from is for init = 'given'")):
        d = {**base, "run": {**base["run"], **run}}
        with pytest.raises(ConfigError, match=msg):
            parse_config(d, base_dir=tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("name, data, max_pct", [("kitti_0042_no_gnss", "kitti_raw_2011_10_03_drive_0042_extract", 1.0),
                                                 ("comma2k19_no_gnss", "comma2k19_example_segment", 5.0)])
def test_cars_without_gnss_drift_within_the_stated_sigma(name, data, max_pct, tmp_path):
    """KITTI 0042 (simulated odometer) and comma2k19 (CAN speed) with no GNSS at all, started
    from the reference's first sample: the end error within 3 stated sigmas and the drift per
    distance within a bound (measured by benchmarks/no_gnss_table.py: 0.066 % and 3.81 %)."""
    from conftest import DATA, require_path
    from terranav.config import load_config
    from terranav.pipeline import run_config

    require_path(DATA / data)
    res = run_config(load_config(REPO / "examples" / f"{name}.toml"), tmp_path)
    m = res.metrics
    assert m["gnss_fixes_used"] == 0 and "gnss_pos" not in m["updates"]
    d = m["drift"]
    assert d["distance_m"] > 500.0
    assert d["end_error_m"] < 3.0 * d["end_sigma_m"]
    assert d["end_error_pct"] < max_pct
    if name.startswith("comma"):
        assert m["init"] == "given" and "reference" in m["init_heading_from"] and "levelling in motion" in m["levelling"]


def test_init_vel_att_cov_enters_the_initial_covariance_and_is_checked():
    """FilterConfig.init_vel_att_cov is the [dv_n, phi] block of the filter's P0 (cross terms
    included); a matrix that is not symmetric positive semi-definite 6x6 is refused."""
    from terranav.core.exceptions import ConfigError
    from terranav.core.filter_config import FilterConfig
    from terranav.engine.navigator import _initial_covariance

    C = np.eye(3)
    cov = velocity_attitude_cov(np.array([1.5, 0.0, 0.0]), C, np.array([0.01, 0.01, 0.1]), np.full(3, 0.05))
    cfg = FilterConfig(init_vel_att_cov=cov)
    lay = cfg.layout()
    P0, _, _ = _initial_covariance(cfg, lay)
    idx = np.r_[lay.V_ID:lay.V_ID + 3, lay.PHI_ID:lay.PHI_ID + 3]
    np.testing.assert_allclose(P0[np.ix_(idx, idx)], cov)
    # the east velocity error and the heading error: [v x] e_D = (v_E, -v_N, 0) -> -1.5 * 0.1^2
    assert P0[lay.V_ID + 1, lay.PHI_ID + 2] == pytest.approx(-1.5 * 0.01)
    bad = cov.copy()
    bad[1, 8 - 3] = bad[5, 1] = 1.0
    for m in (bad, np.eye(5)):
        with pytest.raises(ConfigError, match="init_vel_att_cov"):
            FilterConfig(init_vel_att_cov=m)


# ----------------------------------------------------------------------------- Husky cold start (#18)
def _cold(tmp_path, name, **run_keys):
    from conftest import DATA, require_path
    from terranav.config import load_config
    from terranav.pipeline import run_config

    require_path(DATA / "robot_localization_husky_test1" / "original" / "test1.bag")
    cfg = load_config(REPO / "examples" / "husky_gps_60s_cold.toml")
    cfg = cfg.model_copy(update={"output": cfg.output.model_copy(update={"report": False}),
                                 "run": cfg.run.model_copy(update=run_keys)})
    return run_config(cfg, tmp_path / name)


def _end_and_yaw30(res):
    from terranav.analysis.compare import compare

    e = compare(res.solution, res.inputs.reference)
    t = res.solution.t - res.solution.t[0]
    return float(e.e_h[-1]), float(np.interp(30.0, t, np.unwrap(res.solution.rpy[:, 2])))


@pytest.fixture(scope="module")
def husky_cold_runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("husky_cold")
    return {"bank0": _cold(tmp, "b0", align_yaw0_deg=0.0), "bank43": _cold(tmp, "b43", align_yaw0_deg=43.0),
            "course": _cold(tmp, "course", init="gnss", init_min_speed_mps=0.3)}


@pytest.mark.slow
def test_husky_cold_start_is_no_worse_than_the_course_start(husky_cold_runs):
    """examples/husky_gps_60s_cold.toml (issue #18): the heading bank with GPS for the first 60 s
    uses exactly the first 60 s of fixes and ends the 335 s outage no worse than the same
    example started from the GPS course, from either first hypothesis (measured 16.58 m and
    18.48 m against 19.53 m; benchmarks/no_gnss_table.py)."""
    r0, r43, rc = husky_cold_runs["bank0"], husky_cold_runs["bank43"], husky_cold_runs["course"]
    assert r0.metrics["alignment"]["method"] == "heading-bank"
    assert r0.metrics["updates"]["gnss_pos"]["accepted"] == 150
    ec, _ = _end_and_yaw30(rc)
    for r in (r0, r43):
        e, _ = _end_and_yaw30(r)
        assert e <= 1.0 * ec


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue #18 Husky bullet: the bank's heading at 30 s depends on its first hypothesis "
                   "(-29.5 deg from 0, -17.4 deg from 43; stated sigma 1.2 deg): at 0.2-1 m/s with 2 m GPS the 20 s "
                   "window does not separate the hypotheses")
def test_husky_cold_start_heading_independent_of_the_first_hypothesis(husky_cold_runs):
    _, y0 = _end_and_yaw30(husky_cold_runs["bank0"])
    _, y43 = _end_and_yaw30(husky_cold_runs["bank43"])
    assert abs(math.remainder(y0 - y43, 2 * math.pi)) < 2.0 * D2R


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="issue #18 Husky bullet: the end-of-outage error of the shipped cold-start example "
                   "is 5.56 % of the 298 m driven without GPS (bound 5 %; the GPS-course start 6.55 %); the hand-built "
                   "run of benchmarks/accuracy_outages.py reaches 3.45 %")
def test_husky_cold_start_end_of_outage_within_5_percent(husky_cold_runs):
    res = husky_cold_runs["bank0"]
    e, _ = _end_and_yaw30(res)
    assert e <= 0.05 * 298.0


# ----------------------------------------------------------------------------- GNSS arriving later (#19 point 5)
def _late_gnss_run(seed, t_gnss=60.0):
    """A 3-minute stop-and-go robot drive (1 m/s, 90 deg turns, stops; MEMS IMU, wheel encoders)
    navigated as a local start with GNSS (1 Hz, 1 m) from ``t_gnss`` on: the start placed at the
    first used fix with the sigma of the distance driven before it
    (local_start.origin_at_first_fix), the heading 10 deg off with a 10 deg sigma."""
    import sys

    sys.path.insert(0, str(REPO / "tests"))
    from _sim_drives import indoor_imu_model
    from terranav.analysis.compare import compare
    from terranav.core import ins
    from terranav.core.filter_config import FilterConfig
    from terranav.core.imu import filter_noise
    from terranav.engine.navigator import Navigator
    from terranav.estimation.local_start import origin_at_first_fix

    b = TrajectoryBuilder(LLA0, yaw0=0.4, speed0=1.0)
    for leg in range(12):
        b = b.cruise(5.0).turn((-1) ** leg * np.pi / 2, radius=3.0)
        if leg % 2:
            b = b.stop(decel=0.5, hold=4.0).accelerate(1.0, accel=0.5)
    traj = b.cruise(10.0).build()
    imu0, truth = ideal_imu(traj, 100.0)
    imu, _ = corrupt_imu(imu0, indoor_imu_model(), seed=seed)
    odo = simulate_odometer(traj, 10.0, speed_noise_std=0.02, seed=seed + 100).data
    odo = dataclasses.replace(odo, t=odo.t[1:], speed=odo.speed[1:], std=None if odo.std is None else odo.std[1:])
    g = simulate_gnss(traj, 1.0, sigma_ned=(1.0, 1.0, 2.0), seed=seed + 200).data
    used = g.t >= truth.t[0] + t_gnss
    g_used = dataclasses.replace(g, t=g.t[used], lla=g.lla[used], std_ned=g.std_ned[used], vel_n=None, vel_std=None)
    lla0, pos_std, _ = origin_at_first_fix(imu, odo, g_used)
    rpy0 = truth.rpy[0] + np.array([0.0, 0.0, 10.0 * D2R])
    v0 = euler_to_dcm_(rpy0) @ (euler_to_dcm_(truth.rpy[0]).T @ truth.v_n[0])
    cfg = FilterConfig(noise=filter_noise(indoor_imu_model(), scale_factors=False), init_pos_std=pos_std,
                       init_vel_std=np.full(3, 0.2), init_att_std=np.array([0.5, 0.5, 10.0]) * D2R, use_nhc=True,
                       nhc_sigma_lateral=0.1, nhc_sigma_vertical=0.1, odometer_sigma=0.05, gate_probability=1.0,
                       gnss_sigma_ned=np.array([1.0, 1.0, 2.0]), use_gnss_velocity=False, smoother=True,
                       yaw_nullspace_reset=True)
    sol = Navigator(cfg).run(imu, ins.nav_from(lla0, v0, rpy=rpy0), gnss=g, odometer=odo, gnss_mask=used)
    out = {}
    for name, tr in (("forward", sol.trajectory()), ("smoothed", sol.trajectory(smoothed=True))):
        e = compare(tr, truth)
        te = e.t - truth.t[0]
        sh = np.hypot(e.std["pos"][:, 0], e.std["pos"][:, 1])
        out[name] = (te, e.e_h, sh)
    return out, float(np.sum(np.abs(odo.speed[odo.t < truth.t[0] + t_gnss])) * 0.1)


def euler_to_dcm_(rpy):
    from terranav.core.rotation import euler_to_dcm

    return euler_to_dcm(np.asarray(rpy, float))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1])
def test_gnss_arriving_later_ties_the_local_start(seed):
    """GNSS from 60 s on, a local start (simulation, known truth): before the first fix the
    forward error (the start placed at the first fix, tens of metres off) is within the stated
    sigma of the distance driven; from 5 s after it the forward error is that of a GNSS/INS run
    (below 3 m); the smoother carries the tie back: before the first fix its error is a small
    fraction of the forward one (measured: docs/no-gnss.md)."""
    out, driven = _late_gnss_run(seed)
    te, e_f, s_f = out["forward"]
    before, after = te < 59.0, te > 65.0
    assert 20.0 < driven < 80.0
    assert np.all(e_f[before] < 3.0 * s_f[before])
    assert e_f[before].max() > 5.0                    # the start is really unknown before the fix
    assert np.sqrt(np.mean(e_f[after] ** 2)) < 3.0
    te_s, e_s, s_s = out["smoothed"]
    b_s = (te_s > 1.0) & (te_s < 59.0)
    assert np.sqrt(np.mean(e_s[b_s] ** 2)) < 0.25 * np.sqrt(np.mean(e_f[before] ** 2))
    assert np.sqrt(np.mean(e_s[b_s] ** 2)) < 5.0


@pytest.mark.slow
def test_husky_gnss_after_120s_is_tied_to_the_first_fix(tmp_path):
    """examples/husky_gps_after_120s.toml: before the first used fix the forward error (the
    start placed at that fix) is within the stated sigma of the distance driven; after it the
    run is a GNSS/INS/odometry run (measured 1.90 m RMS from 10 s after the fix); the smoother
    carries the tie back (measured 4.87 m RMS before the fix against 126.32 m forward)."""
    from conftest import DATA, require_path
    from terranav.analysis.compare import compare
    from terranav.config import load_config
    from terranav.pipeline import run_config

    require_path(DATA / "robot_localization_husky_test1" / "original" / "test1.bag")
    cfg = load_config(REPO / "examples" / "husky_gps_after_120s.toml")
    cfg = cfg.model_copy(update={"output": cfg.output.model_copy(update={"report": False})})
    res = run_config(cfg, tmp_path / "late")
    t_fix = res.metrics["outage_intervals_s"][0][1]
    assert "first used GNSS fix" in res.metrics["origin"]
    ef = compare(res.solution, res.inputs.reference)
    es = compare(res.smoothed, res.inputs.reference)
    sf = np.hypot(ef.std["pos"][:, 0], ef.std["pos"][:, 1])
    before, after = ef.t < t_fix, ef.t > t_fix + 10.0
    assert np.all(ef.e_h[before] < 2.0 * sf[before]) and ef.e_h[before].max() > 50.0
    assert np.sqrt(np.mean(ef.e_h[after] ** 2)) < 3.0
    rms_s = np.sqrt(np.mean(es.e_h[es.t < t_fix] ** 2))
    assert rms_s < 10.0 and rms_s < 0.1 * np.sqrt(np.mean(ef.e_h[before] ** 2))


# ----------------------------------------------------------------------------- odometer scale as a consider state
def test_consider_update_never_moves_the_consider_state():
    """The Schmidt-Kalman update (core.kalman.update_consider_s) against the textbook form: the
    gain's row of the consider state is zero, the Joseph-form covariance with that gain; the
    consider state's estimate and variance are untouched, and the other states' covariance is
    at least that of the optimal update (it gives up the consider state's correction)."""
    from terranav.core.kalman import update_consider_s, update_s

    rng = np.random.default_rng(3)
    n, m, k = 6, 2, 4
    A = rng.normal(size=(n, n))
    P0 = A @ A.T + n * np.eye(n)
    H = rng.normal(size=(m, n))
    R = np.diag([0.3, 0.5])
    y = rng.normal(size=m)
    x0 = rng.normal(size=n) * 0.1
    x, P = x0.copy(), P0.copy()
    nis, ok, _ = update_consider_s(x, P, y, H, R, np.inf, False, k)
    S = H @ P0 @ H.T + R
    K = P0 @ H.T @ np.linalg.inv(S)
    K[k] = 0.0
    IKH = np.eye(n) - K @ H
    assert ok and nis == pytest.approx(float((y - H @ x0) @ np.linalg.solve(S, y - H @ x0)))
    np.testing.assert_allclose(x, x0 + K @ (y - H @ x0), atol=1e-12)
    np.testing.assert_allclose(P, IKH @ P0 @ IKH.T + K @ R @ K.T, atol=1e-10)
    assert x[k] == x0[k] and P[k, k] == pytest.approx(P0[k, k], rel=1e-12)
    xo, Po = x0.copy(), P0.copy()
    update_s(xo, Po, y, H, R, np.inf, False)
    keep = [i for i in range(n) if i != k]
    d = P[np.ix_(keep, keep)] - Po[np.ix_(keep, keep)]
    assert np.linalg.eigvalsh(0.5 * (d + d.T)).min() > -1e-10
    assert Po[k, k] < P0[k, k]                      # the optimal update does move the scale


@pytest.mark.slow
def test_indoor_robot_odometer_scale_against_truth():
    """The simulated indoor robot with a 3 % encoder scale error (true filter scale
    1 / 1.03 - 1 = -2.9 %) and a 5 % scale prior, ZUPT/ZARU on: the estimated scale is within 3
    of its sigmas of the truth; as a consider state (odometer.scale_consider) it stays at 0 with
    its 5 % prior, which covers the truth, the stated end sigma grows by the scale's share and
    covers the end error (3 sigma)."""
    import sys

    sys.path.insert(0, str(REPO / "tests"))
    from _sim_drives import indoor_runs

    true_scale = 1.0 / 1.03 - 1.0
    est = indoor_runs(0, odo_scale_error=0.03, zupt_cases=(True,), odometer_scale_sigma=0.05)[True]
    con = indoor_runs(0, odo_scale_error=0.03, zupt_cases=(True,), odometer_scale_sigma=0.05,
                      odometer_scale_consider=True)[True]
    assert abs(est["odo_scale_est"] - true_scale) < 3.0 * est["odo_scale_sigma"], est
    # no update moves it: its sigma is the prior's plus the scale's small process noise
    assert con["odo_scale_est"] == 0.0 and con["odo_scale_sigma"] == pytest.approx(0.05, rel=1e-3)
    assert abs(con["odo_scale_est"] - true_scale) < con["odo_scale_sigma"]
    assert con["end_sigma_m"] > est["end_sigma_m"]
    assert con["end_error_m"] < 3.0 * con["end_sigma_m"], con
