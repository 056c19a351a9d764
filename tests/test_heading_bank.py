"""Heading from nothing (issue #18, terranav.estimation.heading_bank): a bank of filters over
heading hypotheses on a simulated drive with known truth that starts at 10 m/s inside a
turn -- the selected start does not depend on the first hypothesis, its errors match its
sigmas, and the filter started from it converges; the heading-free start quantities
(position, speed, levelling with the turn's centripetal acceleration removed); bad input."""

from __future__ import annotations

import numpy as np
import pytest

from terranav.core import rotation
from terranav.core.exceptions import InputError
from terranav.core.filter_config import FilterConfig
from terranav.core.imu import filter_noise, get_preset
from terranav.engine.navigator import Navigator
from terranav.analysis.evaluate import compare
from terranav.estimation import align
from terranav.estimation.heading_bank import heading_bank, start_kinematics
from terranav.sim import TrajectoryBuilder, corrupt_imu, ideal_imu, simulate_gnss, simulate_odometer

D2R = np.pi / 180.0
LEVER = np.array([0.5, 0.0, -1.0])
YAW_TRUE = 130.0 * D2R
T0 = 2.5          #: start [s]: mid-turn


@pytest.fixture(scope="module")
def drive():
    b = TrajectoryBuilder([49.0 * D2R, 8.5 * D2R, 120.0], yaw0=YAW_TRUE, speed0=10.0)
    b.turn(113.0 * D2R, radius=25.0, bank=2.0 * D2R).accelerate(20.0, 10.0).cruise(20.0)
    b.turn(-np.pi / 2, radius=80.0).cruise(30.0)
    traj = b.build()
    imu0, truth = ideal_imu(traj, 100.0)
    imu, _ = corrupt_imu(imu0, get_preset("tactical"), seed=3)
    g = simulate_gnss(traj, 1.0, sigma_ned=(3.0, 3.0, 5.0), lever_arm_b=LEVER, seed=4).data
    odo = simulate_odometer(traj, 10.0, speed_noise_std=0.05, seed=5).data
    cfg = FilterConfig(noise=filter_noise("tactical"), lever_arm_gnss_b=LEVER, gnss_sigma_ned=np.array([3.0, 3.0, 5.0]))
    # start inside the turn (the builder's turns ease in: at their first sample the rate is 0)
    imu = imu.slice_time(T0)
    m, mo = g.t >= T0, odo.t >= T0
    g = g.__class__(g.t[m], g.lla[m], g.std_ned[m], source=g.source)
    odo = odo.__class__(odo.t[mo], odo.speed[mo], None if odo.std is None else odo.std[mo], source=odo.source)
    truth = truth.slice(truth.t >= imu.t[0] - 1e-9)
    assert truth.t[0] == pytest.approx(imu.t[0])
    return traj, imu, truth, g, odo, cfg


def _yaw_err_deg(nav0, truth, k=0):
    return np.degrees(rotation.wrap_angle(rotation.quat_to_euler(nav0[6:10][None])[0, 2] - truth.rpy[k, 2]))


def test_start_kinematics_are_heading_free_and_right(drive):
    """Inside the opening 25 m turn at 10 m/s (4 m/s^2 centripetal): the levelling with the
    turn removed is right within its sigma, raw levelling is ~20 deg off; speed and position
    from the gyro-rotated track fit within their sigmas (positions only) or the odometer."""
    traj, imu, truth, g, odo, cfg = drive
    for o in (None, odo):
        k = start_kinematics(imu, g, o, lever_arm_b=LEVER)
        tilt = np.degrees(np.array([k["roll"], k["pitch"]]) - truth.rpy[0, :2])
        assert np.all(np.abs(tilt) < max(3.0 * np.degrees(k["std_tilt_rad"]), 1.0)), (tilt, k)
        assert abs(k["speed_mps"] - np.hypot(*truth.v_n[0, :2])) < 3.0 * k["std_speed_mps"] + 0.05, k
        assert k["speed_from"] == ("odometer" if o is not None else "gnss positions")
    raw = np.degrees(align.level(np.mean(imu.accel[:100], axis=0))[0] - truth.rpy[0, 0])
    assert abs(raw) > 10.0


@pytest.mark.parametrize("with_odo", [False, True])
def test_bank_start_does_not_depend_on_the_first_hypothesis(drive, with_odo):
    """Six first hypotheses spread over the circle (so the truth falls anywhere between two
    of them): the same hypothesis region wins every time by a wide -2 log L margin, and the
    re-linearized start heading agrees with the truth within 3 sigma (and 2 deg)."""
    traj, imu, truth, g, odo, cfg = drive
    o = odo if with_odo else None
    starts = []
    for yaw0 in np.radians([-180.0, -117.0, -45.0, 12.0, 77.0, 150.0]):
        al = heading_bank(imu, g, o, cfg, yaw0=yaw0)
        assert al.method == "heading-bank" and al.t0_s == imu.t[0] and al.info["state_at"] == "start"
        best = al.info["bank_yaw_best_deg"]
        assert abs(np.degrees(rotation.wrap_angle(best * D2R - truth.rpy[0, 2]))) <= 180.0 / 12 + 1e-9
        assert al.info["bank_margin"] > 10.0
        e = _yaw_err_deg(al.nav0, truth)
        assert abs(e) < min(2.0, 3.0 * np.degrees(al.std_att_rad[2])), (yaw0, e, al.std_att_rad)
        starts.append(e)
    assert np.ptp(starts) < 0.5, starts


def test_without_refinement_the_winner_is_a_grid_heading_with_the_bank_sigma(drive):
    traj, imu, truth, g, odo, cfg = drive
    al = heading_bank(imu, g, odo, cfg, yaw0=0.3, refine=0, n_headings=8)
    yaw = rotation.quat_to_euler(al.nav0[6:10][None])[0, 2]
    grid = rotation.wrap_angle(0.3 + 2 * np.pi * np.arange(8) / 8)
    assert np.min(np.abs(rotation.wrap_angle(grid - yaw))) < 1e-9
    assert al.std_att_rad[2] == pytest.approx(np.pi / 8)
    assert abs(_yaw_err_deg(al.nav0, truth)) <= 22.5


def test_filter_from_the_bank_converges_like_one_from_the_truth(drive):
    """The run's filter from the bank's start: yaw error below 2 deg from 10 s on, and the
    horizontal RMSE from 10 s within 10 % (+0.1 m) of the same filter started from the true
    attitude and velocity at the bank's position (and its sigma): the position a start can
    know from the fixes. (From the true position with 0.1 m the filter is better for longer:
    a tactical INS keeps a known start position for minutes; measured 1.15 against 1.57 m.)"""
    import dataclasses

    from terranav.core import ins

    traj, imu, truth, g, odo, cfg = drive
    al = heading_bank(imu, g, odo, cfg, yaw0=-2.0)
    sol = Navigator(al.apply(cfg)).run(imu, al.nav0, gnss=g, odometer=odo)
    cfg_t = dataclasses.replace(cfg, init_pos_std=np.array(al.std_pos_m))
    ref = Navigator(cfg_t).run(imu, ins.nav_from(al.nav0[0:3], truth.v_n[0], truth.rpy[0]), gnss=g, odometer=odo)
    out = []
    for s in (sol, ref):
        es = compare(s.trajectory(), truth)
        late = es.t >= imu.t[0] + 10.0
        out.append((np.sqrt(np.mean(es.e_h[late] ** 2)), np.degrees(np.max(np.abs(es.att[late, 2])))))
    assert out[0][1] < 2.0, out
    assert out[0][0] < 1.1 * out[1][0] + 0.1, out


def test_initialize_moving_bank_and_bad_input(drive):
    traj, imu, truth, g, odo, cfg = drive
    al = align.initialize(imu, g, odo, config=cfg, moving="bank", bank={"window_s": 15.0})
    assert al.method == "heading-bank" and al.info["bank_window_s"][1] - imu.t[0] == pytest.approx(15.0, abs=0.02)
    with pytest.raises(InputError, match="moving"):
        align.initialize(imu, g, config=cfg, moving="magic")
    with pytest.raises(InputError, match="n_headings"):
        heading_bank(imu, g, None, cfg, n_headings=2)
    with pytest.raises(InputError, match="below"):
        heading_bank(imu, g, None, cfg, speed_min=50.0)
    with pytest.raises(InputError, match="at least 3 GNSS fixes"):
        heading_bank(imu, g.__class__(g.t[:2], g.lla[:2], g.std_ned[:2]), None, cfg)
