"""Analytic checks of the METRICS.md definitions in terranav.analysis.evaluate."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from terranav.analysis import evaluate as ev
from terranav.core.earth import local_ne_to_lla
from terranav.core.rotation import dcm_to_euler, euler_to_dcm, euler_to_quat, quat_to_dcm, rotvec_to_dcm, slerp, wrap_angle
from terranav.core.types import GnssData, Trajectory

LLA0 = np.array([math.radians(49.01), math.radians(8.43), 115.0])
D2R = math.pi / 180.0


def make_traj(t, ned, v_n=None, rpy=None, source="traj", std=None, extra=None):
    t = np.asarray(t, float)
    ned = np.asarray(ned, float)
    if v_n is None:
        v_n = np.gradient(ned, t, axis=0)
    if rpy is None:
        rpy = np.zeros((len(t), 3))
    return Trajectory(t, local_ne_to_lla(ned, LLA0), v_n, rpy, source=source, std=std or {}, extra=extra or {})


def straight(t, speed=10.0, yaw=0.0):
    """Straight line from LLA0 along ``yaw`` at ``speed``."""
    t = np.asarray(t, float)
    d = speed * (t - t[0])
    ned = np.stack([d * math.cos(yaw), d * math.sin(yaw), np.zeros_like(t)], axis=1)
    v = np.tile([speed * math.cos(yaw), speed * math.sin(yaw), 0.0], (len(t), 1))
    rpy = np.tile([0.0, 0.0, yaw], (len(t), 1))
    return ned, v, rpy


def test_constant_offset_gives_exact_rmse_and_cep():
    t = np.arange(0, 1201) * 0.125
    ned, v, rpy = straight(t, 12.0, 0.3)
    ref = make_traj(t, ned, v, rpy, "ref")
    sol = make_traj(t, ned + [3.0, 4.0, -1.0], v + [0.1, -0.2, 0.0], rpy, "sol")
    e = ev.compare(sol, ref)
    m = ev.metrics(e)
    for k in ("horizontal_rmse_m", "horizontal_max_m", "cep50_m", "cep95_m", "horizontal_mean_m"):
        assert m[k] == pytest.approx(5.0, abs=1e-6)
    assert m["north_rmse_m"] == pytest.approx(3.0, abs=1e-6)
    assert m["east_rmse_m"] == pytest.approx(4.0, abs=1e-6)
    assert m["vertical_rmse_m"] == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(e.e_v, 1.0, atol=1e-6)  # solution 1 m higher: up positive
    assert m["velocity_north_rmse_mps"] == pytest.approx(0.1, abs=1e-12)
    assert m["velocity_east_rmse_mps"] == pytest.approx(0.2, abs=1e-12)
    assert m["velocity_horizontal_rmse_mps"] == pytest.approx(math.hypot(0.1, 0.2), abs=1e-12)
    assert m["epochs"] == len(t)
    assert m["distance_m"] == pytest.approx(12.0 * 150.0, rel=1e-9)
    # a constant offset is invisible to the relative (KITTI) error
    assert m["relative_translation_error_percent"] == pytest.approx(0.0, abs=1e-7)


def test_solution_equal_to_reference_gives_zeros():
    t = np.arange(0, 2001) * 0.1
    ang = 0.01 * t
    ned = np.stack([300 * np.sin(ang), 300 * (1 - np.cos(ang)), 0.02 * t], axis=1)
    rpy = np.stack([0.02 * np.sin(t), 0.01 * np.cos(t), wrap_angle(ang + 3.0)], axis=1)
    ref = make_traj(t, ned, rpy=rpy, source="ref")
    m = ev.metrics(ev.compare(ref, ref))
    for k in ("horizontal_rmse_m", "horizontal_max_m", "cep50_m", "cep95_m", "vertical_rmse_m",
              "roll_rmse_deg", "pitch_rmse_deg", "yaw_rmse_deg", "velocity_horizontal_rmse_mps",
              "relative_translation_error_percent", "relative_rotation_error_deg_per_m"):
        assert m[k] == pytest.approx(0.0, abs=1e-6), k
    assert m["reference_epochs_dropped"] == 0 and m["reference_epochs_outside"] == 0


def test_interpolation_is_exact_for_linear_motion_and_constant_rate_yaw():
    ts = np.arange(0.0, 61.0, 1.0)  # 1 Hz solution
    tr = np.arange(-5.0, 70.0, 0.01) + 0.0037  # 100 Hz reference, offset stamps, wider span
    vel = np.array([7.0, -3.0, 0.5])
    rate = 5.0 * D2R  # yaw rate, crosses +-180 deg

    def traj(t, src):
        rpy = np.stack([np.full_like(t, 2.0 * D2R), np.full_like(t, -3.0 * D2R),
                        wrap_angle(170.0 * D2R + rate * t)], axis=1)
        return make_traj(t, np.outer(t, vel), np.tile(vel, (len(t), 1)), rpy, src)

    sol, ref = traj(ts, "sol"), traj(tr, "ref")
    e = ev.compare(sol, ref)
    inside = (tr >= 0) & (tr <= 60)
    assert len(e.t) == inside.sum()
    assert e.n_reference_outside == (~inside).sum()
    assert np.max(np.abs(e.ned)) < 1e-6
    assert np.max(np.abs(e.vel)) < 1e-12
    assert np.max(np.abs(e.att)) < 1e-9  # slerp exact for rotation about a fixed axis


def test_non_increasing_reference_stamps_dropped_and_counted():
    t = np.arange(0, 101) * 0.1
    t_bad = t.copy()
    t_bad[20] = t_bad[19]          # duplicate
    t_bad[50:53] = t_bad[50:53] - 1.0  # backward step of three epochs
    ned, v, rpy = straight(t)
    ref = Trajectory(t_bad, local_ne_to_lla(ned, LLA0), v, rpy, source="ref")
    sol = make_traj(t, ned, v, rpy, "sol")
    e = ev.compare(sol, ref)
    assert e.n_reference_dropped == 4
    assert len(e.t) == 101 - 4
    assert np.all(np.diff(e.t) > 0)
    mask = ev.increasing_mask([0.0, 1.0, 1.0, 0.5, 2.0, np.nan, 3.0])
    assert mask.tolist() == [True, True, False, False, True, False, True]


def test_yaw_error_wraps_at_180():
    t = np.arange(0, 11) * 1.0
    ned, v, _ = straight(t)
    ref = make_traj(t, ned, v, np.tile([0, 0, 179.5 * D2R], (11, 1)), "ref")
    sol = make_traj(t, ned, v, np.tile([0, 0, -179.5 * D2R], (11, 1)), "sol")
    e = ev.compare(sol, ref)
    np.testing.assert_allclose(e.att[:, 2] / D2R, 1.0, atol=1e-9)
    m = ev.metrics(e)
    assert m["yaw_rmse_deg"] == pytest.approx(1.0, abs=1e-9)
    # the navigation-frame misalignment of a yaw error is about the down axis
    np.testing.assert_allclose(e.att_n, np.tile([0, 0, 1.0 * D2R], (11, 1)), atol=1e-12)
    np.testing.assert_allclose(wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi])), np.pi)  # (-pi, pi]


def test_lever_arm_moves_solution_to_reference_point():
    t = np.arange(0, 201) * 0.1
    yaw = wrap_angle(0.3 * t)
    rpy = np.stack([np.full_like(t, 0.05), np.full_like(t, -0.02), yaw], axis=1)
    ned = np.stack([5 * t, np.sin(t), np.zeros_like(t)], axis=1)
    lever = np.array([1.2, -0.4, -0.9])
    sol = make_traj(t, ned, rpy=rpy, source="imu")
    ref = make_traj(t, ned + euler_to_dcm(rpy) @ lever, rpy=rpy, source="antenna-point")
    assert ev.compare(sol, ref).e_h.max() > 0.5
    e = ev.compare(sol, ref, lever_arm_b=lever)
    assert np.max(np.abs(e.ned)) < 1e-6


def test_outage_metrics_on_straight_line():
    t = np.arange(0, 2401) * 0.125  # 0 .. 300 s, exact binary stamps
    ned, v, rpy = straight(t, 10.0)
    err_e = np.where((t >= 30) & (t <= 90), 0.5 * (t - 30), 0.0)
    err_e += np.where((t >= 210) & (t <= 270), 0.25 * (t - 210), 0.0)
    ref = make_traj(t, ned, v, rpy, "ref")
    sol = make_traj(t, ned + np.stack([0 * t, err_e, 0 * t], 1), v, rpy, "sol")
    outages = ev.outage_schedule(t[0], t[-1], every=180, length=60, first=30)
    assert outages == [(30.0, 90.0), (210.0, 270.0)]
    m = ev.metrics(ev.compare(sol, ref), outages=outages)
    o1, o2 = m["outages"]
    assert o1["start_s"] == 30.0 and o1["length_s"] == 60.0
    assert o1["distance_m"] == pytest.approx(600.0, abs=1e-6)
    assert o1["horizontal_error_max_m"] == pytest.approx(30.0, abs=1e-6)
    assert o1["horizontal_error_end_m"] == pytest.approx(30.0, abs=1e-6)
    assert o1["percent"] == pytest.approx(5.0, abs=1e-6)
    assert o2["horizontal_error_max_m"] == pytest.approx(15.0, abs=1e-6)
    assert o2["percent"] == pytest.approx(2.5, abs=1e-6)
    assert m["outage_horizontal_error_max_rms_m"] == pytest.approx(math.sqrt((30**2 + 15**2) / 2), abs=1e-6)
    assert m["outage_percent_max"] == pytest.approx(5.0, abs=1e-6)
    # boundaries between epochs: distance from the interpolated reference, end error at last epoch <= t1
    o = ev.outage_metrics(ev.compare(sol, ref), [(30.05, 90.05)])["outages"][0]
    assert o["distance_m"] == pytest.approx(600.0, abs=1e-6)
    assert o["horizontal_error_end_m"] == pytest.approx(30.0, abs=1e-6)  # epoch 90.0; error 0 after 90
    # an outage outside the compared span is reported as not covered
    far = ev.outage_metrics(ev.compare(sol, ref), [(400.0, 460.0)])
    assert far["outages"][0]["covered"] is False and far["outages"][0]["distance_m"] != far["outages"][0]["distance_m"]


def test_outage_schedule_and_parsing():
    assert ev.outage_schedule(100.0, 700.0) == [(130.0, 190.0), (310.0, 370.0), (490.0, 550.0)]
    assert ev.outage_schedule(0.0, 89.0) == []
    assert ev.outage_intervals([(200, 90), (30, 60)], t_start=1000.0) == [(1030.0, 1090.0), (1200.0, 1290.0)]
    assert ev.parse_outages("every=180,length=60,first=30", 0.0, 400.0) == [(30.0, 90.0), (210.0, 270.0)]
    assert ev.parse_outages("30:60,200:90", 10.0, 1e9) == [(40.0, 100.0), (210.0, 300.0)]
    assert ev.parse_outages("", 0, 1) == []
    with pytest.raises(ValueError):
        ev.outage_intervals([(0, 60), (30, 60)])
    with pytest.raises(ValueError):
        ev.parse_outages("every=180,lenght=60", 0, 1000)
    with pytest.raises(ValueError):
        ev.outage_schedule(0, 1000, every=50, length=60)


def test_kitti_relative_error_of_one_percent_along_track_scale():
    t = np.arange(0, 1501) * 0.1  # 10 Hz, 10 m/s, 1500 m
    ned, v, rpy = straight(t, 10.0, 0.7)
    ref = make_traj(t, ned, v, rpy, "ref")
    sol = make_traj(t, 1.01 * ned, 1.01 * v, rpy, "sol")
    r = ev.relative_translation_error(ev.compare(sol, ref))
    # segment end overshoots L by less than one 1 m step: 1.00 % <= error < 1.01 %
    assert 1.0 - 1e-6 <= r["relative_translation_error_percent"] <= 1.01
    assert set(r["relative_translation_error_percent_by_length"]) == set(ev.KITTI_LENGTHS_M)
    n_expected = sum(len([i for i in range(0, 1501, 10) if i + L + 1 <= 1500]) for L in ev.KITTI_LENGTHS_M)
    assert abs(r["relative_segments"] - n_expected) <= len(ev.KITTI_LENGTHS_M)
    assert r["relative_rotation_error_deg_per_m"] == pytest.approx(0.0, abs=1e-9)
    # a path shorter than 100 m has no segment
    short = ev.relative_translation_error(ev.compare(ref.slice(slice(0, 90)), ref.slice(slice(0, 90))))
    assert short["relative_segments"] == 0 and math.isnan(short["relative_translation_error_percent"])


def test_kitti_heading_error_at_start_frame():
    # a solution rotated by 1 deg about the start (positions and yaw): relative poses are identical
    t = np.arange(0, 1001) * 0.1
    ned, v, rpy = straight(t, 10.0, 0.2)
    ref = make_traj(t, ned, v, rpy, "ref")
    R = euler_to_dcm(np.array([0, 0, 1.0 * D2R]))
    sol = make_traj(t, ned @ R.T, v @ R.T, rpy + [0, 0, 1.0 * D2R], "sol")
    r = ev.relative_translation_error(ev.compare(sol, ref))
    assert r["relative_translation_error_percent"] == pytest.approx(0.0, abs=1e-6)
    # heading off by 1 deg but positions right: translation error = 2 sin(0.5 deg) of the chord
    sol2 = make_traj(t, ned, v, rpy + [0, 0, 1.0 * D2R], "sol2")
    r2 = ev.relative_translation_error(ev.compare(sol2, ref))
    assert r2["relative_translation_error_percent"] == pytest.approx(200 * math.sin(0.5 * D2R), rel=0.02)


def test_nees_of_gaussian_errors_matches_dimension():
    rng = np.random.default_rng(1)
    n = 20000
    t = np.arange(n) * 0.01
    ned, v, rpy = straight(t, 5.0, 0.4)
    ref = make_traj(t, ned, v, rpy, "ref")
    sp, sv, sa = np.array([1.0, 2.0, 0.5]), np.array([0.1, 0.1, 0.05]), np.array([0.01, 0.01, 0.02])
    sol = make_traj(t, ned + rng.normal(size=(n, 3)) * sp, v + rng.normal(size=(n, 3)) * sv,
                    rpy + rng.normal(size=(n, 3)) * sa, "sol",
                    std={"pos": np.tile(sp, (n, 1)), "vel": np.tile(sv, (n, 1)), "rpy": np.tile(sa, (n, 1))})
    e = ev.compare(sol, ref)
    lo, hi = ev.chi2_bounds(3, n, 0.01)
    assert 2.9 < lo < 3.0 < hi < 3.1
    for block in ("pos", "vel", "att"):
        val = ev.nees(e, block)
        assert lo <= val.mean() <= hi, block
    m = ev.metrics(e)
    for block in ("pos", "vel", "att"):
        assert m[f"nees_{block}_dof"] == 3
        assert m[f"nees_{block}_fraction_inside_95"] == pytest.approx(0.95, abs=0.01)


def test_nees_with_full_covariances_including_attitude():
    rng = np.random.default_rng(2)
    n = 10000
    t = np.arange(n) * 0.01
    ned, v, rpy = straight(t, 5.0, 1.0)
    rpy = rpy + [0.03, -0.02, 0.0]
    A = np.array([[1.0, 0.0, 0.0], [0.6, 0.8, 0.0], [0.1, -0.3, 0.4]])
    P = A @ A.T
    Pa = P * 1e-4
    phi = rng.normal(size=(n, 3)) @ (A.T * 1e-2)
    C_sol = rotvec_to_dcm(phi) @ euler_to_dcm(rpy)
    sol = make_traj(t, ned + rng.normal(size=(n, 3)) @ A.T, v, dcm_to_euler(C_sol), "sol",
                    extra={"cov_pos": np.tile(P, (n, 1, 1)), "cov_att": np.tile(Pa, (n, 1, 1))})
    e = ev.compare(sol, ref := make_traj(t, ned, v, rpy, "ref"))
    assert ref.source == "ref"
    np.testing.assert_allclose(e.att_n, phi, atol=1e-9)
    lo, hi = ev.chi2_bounds(3, n, 0.01)
    assert lo <= ev.nees(e, "pos").mean() <= hi
    assert lo <= ev.nees(e, "att").mean() <= hi
    with pytest.raises(ValueError):
        ev.nees(e, "vel")
    # Monte Carlo helper: the ensemble average of 50 runs at each epoch
    runs = [rng.chisquare(3, size=200) for _ in range(50)]
    avg = ev.average_nees(runs)
    lo50, hi50 = ev.chi2_bounds(3, 50, 0.05)
    assert avg.shape == (200,)
    assert 0.9 < np.mean((avg >= lo50) & (avg <= hi50)) <= 1.0


def test_nis_helpers_and_filter_log():
    rng = np.random.default_rng(3)
    b = ev.FilterLogBuilder("fused")
    S3 = np.array([4.0, 4.0, 9.0])
    for k in range(3000):
        nu = rng.normal(size=3) * np.sqrt(S3)
        b.add_innovation(k * 1.0, "gnss_pos", nu, S3, nis=float(np.sum(nu**2 / S3)), accepted=True)
        s1 = 0.01
        nu1 = rng.normal() * math.sqrt(s1)
        b.add_innovation(k * 1.0 + 0.5, "odometer", [nu1], [s1], accepted=(k % 100 != 0))
    S_full = np.array([[2.0, 0.5], [0.5, 1.0]])
    b.add_innovation(4000.0, "nhc", [1.0, -1.0], S_full)
    log = b.build(states={"gyro_bias": ev.StateHistory([0, 1], np.zeros((2, 3)), np.ones((2, 3)), "rad/s")},
                  labels={"gnss_pos": ["N", "E", "D"]})
    assert log.types == ["gnss_pos", "odometer", "nhc"]
    assert log.innovation.shape == (6001, 3)
    r = log.of_type("odometer")
    assert r["dim"] == 1 and r["innovation"].shape == (3000, 1)
    s = ev.nis_summary(log)
    assert s["gnss_pos"]["dof"] == 3 and s["gnss_pos"]["nis_mean"] == pytest.approx(3.0, abs=0.15)
    assert s["odometer"]["rejected"] == 30 and s["odometer"]["accepted"] == 2970
    assert s["odometer"]["nis_mean"] == pytest.approx(1.0, abs=0.08)
    assert s["gnss_pos"]["fraction_inside_95"] == pytest.approx(0.95, abs=0.015)
    x = np.array([1.0, -1.0])
    assert log.nis[-1] == pytest.approx(x @ np.linalg.solve(S_full, x))
    assert ev.nis(x[None], S_full[None])[0] == pytest.approx(x @ np.linalg.solve(S_full, x))
    assert ev.nis([[1.0, 2.0, np.nan]], [[1.0, 4.0, np.nan]])[0] == pytest.approx(2.0)


def test_gnss_input_rmse_removes_lever_arm_with_reference_attitude():
    t = np.arange(0, 601) * 0.1
    yaw = wrap_angle(0.2 * t)
    rpy = np.stack([np.full_like(t, 0.02), np.full_like(t, 0.01), yaw], axis=1)
    ned = np.stack([3 * t, 10 * np.sin(0.1 * t), np.zeros_like(t)], axis=1)
    ref = make_traj(t, ned, rpy=rpy, source="ref")
    lever = np.array([0.8, 0.3, -1.4])
    tg = np.arange(0, 61) * 1.0 + 0.05
    ant = np.stack([np.interp(tg, t, ned[:, j]) for j in range(3)], axis=1)
    C = quat_to_dcm(slerp(tg, t, euler_to_quat(rpy)))
    ant = ant + C @ lever + [2.0, 0.0, 0.0]  # a constant 2 m north error of the receiver
    g = GnssData(tg[:-1], local_ne_to_lla(ant[:-1], LLA0))  # last fix (60.05) is past the reference
    gm = ev.gnss_metrics(g, ref, lever)
    assert gm["gnss_horizontal_rmse_m"] == pytest.approx(2.0, abs=1e-6)
    assert gm["gnss_fixes"] == 60
    assert abs(ev.gnss_metrics(g, ref)["gnss_horizontal_rmse_m"] - 2.0) > 0.1  # lever arm not removed
    sol = make_traj(t, ned, rpy=rpy, source="sol")
    m = ev.metrics(ev.compare(sol, ref), gnss=g, reference=ref, gnss_lever_arm_b=lever)
    assert m["gnss_horizontal_rmse_m"] == pytest.approx(2.0, abs=1e-6)


def test_constant_offset_removed_variant():
    t = np.arange(0, 1601) * 0.125  # 0..200 s
    ned, v, rpy = straight(t, 20.0)
    drift = np.where(t > 120, 0.1 * (t - 120), 0.0)
    ref = make_traj(t, ned, v, rpy, "camera")
    sol = make_traj(t, ned + np.stack([5.0 + 0 * t, -3.0 + drift, 0 * t], 1), v, rpy, "imu")
    m = ev.metrics(ev.compare(sol, ref), outages=[(120.0, 150.0)], offset_window=(60.0, 110.0))
    c = m["constant_offset_removed"]
    assert c["offset_north_m"] == pytest.approx(5.0, abs=1e-6)
    assert c["offset_east_m"] == pytest.approx(-3.0, abs=1e-6)
    assert c["horizontal_error_final_m"] == pytest.approx(8.0, abs=1e-6)
    assert c["outages"][0]["horizontal_error_end_m"] == pytest.approx(3.0, abs=1e-6)
    assert m["outages"][0]["horizontal_error_end_m"] == pytest.approx(5.0, abs=1e-6)  # (5, 0) at 150 s


def test_write_metrics_json_is_atomic_and_strict(tmp_path):
    d = {"horizontal_rmse_m": np.float64(1.5), "epochs": np.int64(3), "nan": float("nan"),
         "outages": [{"start_s": 30.0, "distance_m": np.nan}], "arr": np.arange(3), "ok": np.bool_(True)}
    p = ev.write_metrics_json(tmp_path / "sub" / "metrics.json", d)
    back = json.loads(p.read_text())
    assert back == {"horizontal_rmse_m": 1.5, "epochs": 3, "nan": None,
                    "outages": [{"start_s": 30.0, "distance_m": None}], "arr": [0, 1, 2], "ok": True}
    assert sorted(x.name for x in p.parent.iterdir()) == ["metrics.json"]


def test_compare_rejects_disjoint_spans():
    t = np.arange(0, 11) * 1.0
    ned, v, rpy = straight(t)
    with pytest.raises(ValueError, match="no reference epoch"):
        ev.compare(make_traj(t + 100, ned, v, rpy), make_traj(t, ned, v, rpy))


def test_filter_log_from_navigator_update_log():
    from types import SimpleNamespace
    names = [f"dr_{a}" for a in "NED"] + [f"dv_{a}" for a in "NED"] + [f"phi_{a}" for a in "NED"] + \
        [f"bg_{a}" for a in "xyz"] + [f"ba_{a}" for a in "xyz"] + ["odo_scale", "mount_pitch", "mount_yaw"]
    k, n = 5, len(names)
    est = np.arange(k * n, dtype=float).reshape(k, n)
    upd = SimpleNamespace(t=np.arange(k) * 1.0, kind=np.array([0, 2, 2, 3, 0]),
                          innovation=np.ones((k, 3)), innovation_var=np.full((k, 3), 4.0), nis=np.full(k, 0.75),
                          accepted=np.array([True, True, False, True, True]), estimates=est, std=est * 0.1,
                          names=names)
    log = ev.FilterLog.from_update_log(upd, name="fused", event_names=("gnss_pos", "gnss_vel", "odometer", "nhc"))
    assert log.types == ["gnss_pos", "odometer", "nhc"]
    assert set(log.states) == {"gyro_bias", "accel_bias", "odometer_scale", "mounting"}
    gb = log.states["gyro_bias"]
    assert gb.unit == "rad/s" and gb.labels == ["x", "y", "z"]
    np.testing.assert_array_equal(gb.value, est[:, 9:12])
    assert log.states["mounting"].labels == ["pitch", "yaw"] and log.states["mounting"].unit == "rad"
    assert log.states["odometer_scale"].unit == "1"
    assert ev.nis_summary(log)["odometer"]["rejected"] == 1


def test_misalignment_sigmas_as_the_navigator_writes_them():
    rng = np.random.default_rng(4)
    n = 8000
    t = np.arange(n) * 0.01
    ned, v, rpy = straight(t, 5.0, 2.5)
    rpy = rpy + [0.05, -0.08, 0.0]
    s_phi = np.array([0.002, 0.003, 0.01])
    phi = rng.normal(size=(n, 3)) * s_phi
    # the filter's convention C_ins = (I - [phi x]) C_true, i.e. exp(-phi) to first order
    sol_rpy = dcm_to_euler(rotvec_to_dcm(-phi) @ euler_to_dcm(rpy))
    sol = make_traj(t, ned, v, sol_rpy, "terranav",
                    std={"pos_ned": np.ones((n, 3)), "vel_ned": np.ones((n, 3)), "att": np.tile(s_phi, (n, 1))})
    e = ev.compare(sol, make_traj(t, ned, v, rpy, "ref"))
    lo, hi = ev.chi2_bounds(3, n, 0.01)
    assert lo <= ev.nees(e, "att").mean() <= hi
    # derived Euler sigmas match the spread of the Euler errors
    np.testing.assert_allclose(np.std(e.att, axis=0), e.std["rpy"].mean(axis=0), rtol=0.05)
    # the Jacobian is the first-order map from misalignment to Euler-angle errors
    dphi = np.array([1e-6, -2e-6, 3e-6])
    r0 = np.array([[0.3, -0.4, 2.0]])
    d_euler = wrap_angle(dcm_to_euler(rotvec_to_dcm(dphi) @ euler_to_dcm(r0[0])) - r0[0])
    np.testing.assert_allclose(ev.misalignment_to_euler_jacobian(r0)[0] @ dphi, d_euler, rtol=1e-4, atol=1e-12)


def test_solution_without_attitude_or_velocity_gives_position_metrics_only():
    t = np.arange(0, 1201) * 0.125
    ned, v, rpy = straight(t, 10.0)
    ref = make_traj(t, ned, v, rpy, "ref")
    gnss_only = Trajectory(t, local_ne_to_lla(ned + [0.0, 2.0, 0.0], LLA0), np.full((len(t), 3), np.nan),
                           np.full((len(t), 3), np.nan), source="gnss-only")
    e = ev.compare(gnss_only, ref)
    assert e.att is None and e.vel is None and e.q_sol is None
    m = ev.metrics(e, outages=[(30.0, 60.0)])
    assert m["horizontal_rmse_m"] == pytest.approx(2.0, abs=1e-6)
    assert "yaw_rmse_deg" not in m and "relative_translation_error_percent" not in m
    assert m["outages"][0]["percent"] == pytest.approx(2.0 / 300.0 * 100.0, abs=1e-6)


def _relative_error_by_the_definition(err, lengths=ev.KITTI_LENGTHS_M, step=10):
    """relative_translation_error's docstring (METRICS.md) segment by segment: 4x4 poses
    T = [C_bn r_n], relative pose T_i^-1 T_j, error pose (T_i^-1 T_j)_sol^-1 (T_i^-1 T_j)_ref."""
    from terranav.core.rotation import quat_to_dcm

    def pose(q, r):
        T = np.eye(4)
        T[:3, :3] = quat_to_dcm(q[None])[0]
        T[:3, 3] = r
        return T

    d, n = err.path_length, len(err.path_length)
    te, re = [], []
    for L in lengths:
        for i in range(0, n, step):
            j = next((k for k in range(i, n) if d[k] > d[i] + L), None)
            if j is None:
                continue
            rel_ref = np.linalg.inv(pose(err.q_ref[i], err.ref_ned[i])) @ pose(err.q_ref[j], err.ref_ned[j])
            rel_sol = np.linalg.inv(pose(err.q_sol[i], err.sol_ned[i])) @ pose(err.q_sol[j], err.sol_ned[j])
            E = np.linalg.inv(rel_sol) @ rel_ref
            te.append(np.linalg.norm(E[:3, 3]) / L)
            c = np.clip((np.trace(E[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
            re.append(np.arccos(c) / L)
    return 100.0 * np.mean(te), np.degrees(np.mean(re)), len(te)


def test_relative_error_equals_the_segment_by_segment_definition():
    """The vectorised relative error against a plain loop over segments, on a curved drive
    with attitude, position and heading errors that vary along it."""
    rng = np.random.default_rng(7)
    t = np.arange(0, 2401) * 0.1                       # 240 s at 10 Hz, about 2.4 km
    yaw = 0.3 + 0.004 * t + 0.4 * np.sin(t / 40.0)
    v_h = 10.0 + 2.0 * np.sin(t / 25.0)
    vn = np.column_stack([v_h * np.cos(yaw), v_h * np.sin(yaw), 0.1 * np.sin(t / 7.0)])
    ned = np.cumsum(vn * 0.1, axis=0)
    rpy = np.column_stack([0.02 * np.sin(t / 9.0), -0.03 + 0.01 * np.cos(t / 13.0), yaw])
    ref = make_traj(t, ned, vn, rpy, "ref")
    d_pos = np.cumsum(rng.standard_normal((len(t), 3)) * 0.05, axis=0)
    d_att = np.cumsum(rng.standard_normal((len(t), 3)) * 2e-4, axis=0)
    sol = make_traj(t, ned * 1.003 + d_pos, vn, rpy + d_att, "sol")
    err = ev.compare(sol, ref)
    r = ev.relative_translation_error(err)
    te, re, count = _relative_error_by_the_definition(err)
    assert r["relative_segments"] == count > 1000
    assert r["relative_translation_error_percent"] == pytest.approx(te, rel=1e-9, abs=1e-12)
    assert r["relative_rotation_error_deg_per_m"] == pytest.approx(re, rel=1e-7, abs=1e-12)
    assert r["relative_translation_error_percent"] > 0.2 and r["relative_rotation_error_deg_per_m"] > 1e-4


def test_compare_on_the_solution_epochs_equals_interpolation():
    """A reference at every solution epoch skips the interpolation (issue #16): the error
    series and every metric equal those of the interpolating path to 1e-9 (that path is
    taken when the solution has one more epoch past the reference's end)."""
    rng = np.random.default_rng(3)
    t = 100.0 + np.arange(0, 3001) * 0.05
    yaw = 0.3 + 0.01 * (t - t[0]) + 0.5 * np.sin(t / 20.0)
    vn = np.column_stack([12.0 * np.cos(yaw), 12.0 * np.sin(yaw), 0.2 * np.sin(t / 5.0)])
    ned = np.cumsum(vn * 0.05, axis=0)
    rpy = np.column_stack([0.03 * np.sin(t / 9.0), -0.02 + 0.01 * np.cos(t / 13.0), yaw])
    ref = make_traj(t, ned, vn, rpy, "ref")
    n = len(t)
    A = rng.standard_normal((n, 3, 3)) * 1e-3
    cov_att = A @ np.swapaxes(A, 1, 2) + np.eye(3) * 1e-6
    sig = np.abs(rng.standard_normal((n, 3))) + 0.1

    d_pos_all = np.cumsum(rng.standard_normal((n + 1, 3)) * 0.02, axis=0)
    d_att_all = np.cumsum(rng.standard_normal((n + 1, 3)) * 1e-4, axis=0)

    def sol_on(tt):
        m = len(tt)
        d_pos, d_att = d_pos_all[:m], d_att_all[:m]
        ned_s = np.vstack([ned, ned[-1:] + vn[-1:] * 0.05])[:m] + d_pos
        v_s = np.vstack([vn, vn[-1:]])[:m] + 0.01
        rpy_s = np.vstack([rpy, rpy[-1:]])[:m] + d_att
        pad = lambda a: np.concatenate([a, a[-1:]])[:m]  # noqa: E731
        return make_traj(tt, ned_s, v_s, rpy_s, "sol", std={"pos_ned": pad(sig), "vel_ned": pad(sig) * 0.1,
                                                               "att": pad(sig) * 1e-3},
                         extra={"cov_att": pad(cov_att)})

    fast = ev.compare(sol_on(t), ref)
    slow = ev.compare(sol_on(np.append(t, t[-1] + 0.05)), ref)
    assert len(fast) == len(slow) == n
    for name in ("ned", "e_h", "e_v", "sol_ned", "vel", "att", "att_n"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=0, atol=1e-9, err_msg=name)
    assert abs(np.abs(np.sum(fast.q_sol * slow.q_sol, axis=1)) - 1.0).max() < 1e-12
    for key in ("pos", "vel", "att", "rpy"):
        np.testing.assert_allclose(fast.std[key], slow.std[key], rtol=1e-9, atol=1e-15, err_msg=key)
    np.testing.assert_allclose(fast.cov["att"], slow.cov["att"], rtol=1e-9, atol=1e-18)
    mf, ms = ev.metrics(fast), ev.metrics(slow)
    assert set(mf) == set(ms)
    for k, v in mf.items():
        if isinstance(v, float):
            assert v == pytest.approx(ms[k], rel=1e-9, abs=1e-12), k
    assert mf["horizontal_rmse_m"] > 0.01 and mf["yaw_rmse_deg"] > 1e-3 and mf["nees_att_mean"] > 0
