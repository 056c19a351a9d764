"""Bridging GNSS outages: IMU-detected standstill on a simulated drive, periodic outages
with per-outage metrics, and the real-data targets of issue #5 (slow; they run the
benchmark's own functions, benchmarks/accuracy_outages.py, on ../shared data)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from terranav.core import ins
from terranav.analysis.evaluate import compare, outage_metrics, outage_schedule
from terranav.core.filter_config import FilterConfig, ImuNoise
from terranav.measurements import ZARU, ZUPT
from terranav.engine.navigator import Navigator

BENCH = Path(__file__).resolve().parents[1] / "benchmarks" / "accuracy_outages.py"


def _bench():
    spec = importlib.util.spec_from_file_location("accuracy_outages", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def stop_and_go():
    from terranav.core.imu import IMU_PRESETS
    from terranav.sim.gnss import simulate_gnss
    from terranav.sim.imu import corrupt_imu, ideal_imu
    from terranav.sim.odometer import simulate_odometer
    from terranav.sim.trajectory import TrajectoryBuilder

    b = TrajectoryBuilder(np.array([np.radians(40.0), np.radians(10.0), 300.0]), yaw0=1.0)
    b.stand(15)
    for k in range(3):
        b.accelerate(12, accel=1.5).cruise(40).turn((-1) ** k * np.pi / 2, radius=50).cruise(40).stop(decel=2, hold=20)
    traj = b.build()
    imu0, truth = ideal_imu(traj, 100.0)
    imu, _ = corrupt_imu(imu0, IMU_PRESETS["mems"], seed=5)
    # road and engine vibration while moving (0.3 m/s^2, 0.005 rad/s per sample): what lets
    # an IMU-only detector tell standing from cruising; a vibration-free simulated cruise
    # is indistinguishable from rest for any detector
    rng = np.random.default_rng(8)
    moving = (np.interp(imu.t, truth.t, truth.extra["speed"]) > 0.05)[:, None]
    dt = 0.01
    imu = type(imu)(imu.t, imu.gyro + moving * rng.normal(0, 0.005, imu.gyro.shape) * dt,
                    imu.accel + moving * rng.normal(0, 0.3, imu.accel.shape) * dt, kind=imu.kind,
                    time_base=imu.time_base)
    odo = simulate_odometer(traj, 10.0, scale_error=0.003, speed_noise_std=0.02, seed=6, meters_per_tick=0.02)
    gnss = simulate_gnss(traj, 1.0, sigma_ned=(1.0, 1.0, 2.0), seed=7).data
    nav0 = ins.nav_from(truth.lla[0], truth.v_n[0], truth.rpy[0])
    return traj, imu, truth, odo.data, gnss, nav0


def _cfg(**kw):
    base = dict(noise=ImuNoise.from_datasheet(0.2, 0.1, 2.0, accel_bias_mg=2.5, corr_time_s=300.0),
                gnss_sigma_ned=np.array([1.0, 1.0, 2.0]), use_gnss_velocity=False,
                init_att_std=np.radians([0.1, 0.1, 0.5]), odometer_time_offset=0.05)
    base.update(kw)
    return FilterConfig(**base)


def test_imu_detected_standstill_zupt(stop_and_go):
    """ZUPT/ZARU from the IMU alone: events only while the truth stands still, and the
    velocity at the last stop is held to centimetres without GNSS in the last 60 s."""
    traj, imu, truth, _, gnss, nav0 = stop_and_go
    cfg = _cfg(use_nhc=True, zupt_source="imu", estimate_mounting=False)
    t_cut = imu.t[-1] - 60.0
    sol = Navigator(cfg).run(imu, nav0, gnss=gnss, gnss_mask=gnss.t < t_cut)
    u = sol.updates
    tz = u.t[u.kind == ZUPT]
    assert len(tz) > 100 and np.any(u.kind == ZARU)
    speed = np.interp(tz, truth.t, truth.extra["speed"])
    assert np.all(speed < 0.05), speed.max()
    # second half of the last stop (20 s): truth stands; the filter's speed is small
    still = (truth.t > imu.t[-1] - 10.0) & (truth.t < imu.t[-1] - 1.0)
    assert np.all(truth.extra["speed"][still] == 0) and still.sum() > 500
    v = np.linalg.norm(sol.nav[still, 3:6], axis=1)
    assert v.max() < 0.05
    # without ZUPT the same stop drifts
    sol0 = Navigator(_cfg(use_nhc=True, zupt=False)).run(imu, nav0, gnss=gnss, gnss_mask=gnss.t < t_cut)
    assert np.linalg.norm(sol0.nav[still, 3:6], axis=1).max() > 2 * v.max()


def test_periodic_outages_with_odometer(stop_and_go):
    """A periodic pattern (20 s every 60 s, first at 30 s) on the simulated drive: every
    outage is scored, and INS + odometer + NHC bridges them far better than INS alone."""
    traj, imu, truth, odo, gnss, nav0 = stop_and_go
    outs = outage_schedule(imu.t[0], imu.t[-1], every=60.0, length=20.0, first=30.0)
    keep = np.ones(len(gnss), bool)
    for a, b in outs:
        keep &= (gnss.t < a) | (gnss.t > b)
    res = {}
    for name, cfg, o in (("odo", _cfg(use_nhc=True, estimate_odometer_scale=True, estimate_mounting=True), odo),
                         ("ins", _cfg(), None)):
        sol = Navigator(cfg).run(imu, nav0, gnss=gnss, odometer=o, gnss_mask=keep)
        res[name] = outage_metrics(compare(sol.trajectory(), truth), outs)
    assert len(res["odo"]["outages"]) == len(outs) >= 4
    assert all(r["covered"] for r in res["odo"]["outages"])
    maxima = np.array([r["horizontal_error_max_m"] for r in res["odo"]["outages"]])
    assert res["odo"]["outage_horizontal_error_max_rms_m"] == pytest.approx(np.sqrt(np.mean(maxima**2)))
    long_ = [r for r in res["odo"]["outages"] if r["distance_m"] > 200.0]
    assert len(long_) >= 2 and max(r["percent"] for r in long_) < 1.0
    assert res["odo"]["outage_horizontal_error_max_rms_m"] < 0.2 * res["ins"]["outage_horizontal_error_max_rms_m"]


# ----------------------------------------------------------------------------------------
# real data (slow)
# ----------------------------------------------------------------------------------------
@pytest.mark.slow
def test_kitti_outage_targets(shared_data):
    """KITTI 0042, simulated 1 Hz GNSS and odometer, IMU latency from terranav.estimation.timecal:
    INS + odometer + NHC <= 1 % of the distance in the 60 s and the 90 s outage;
    INS + NHC <= 3 % (60 s) and <= 2 % (90 s); the odometer scale and the mounting are
    estimated (not configured)."""
    bench = _bench()
    rows = bench.kitti_outage_runs(bench.kitti_inputs(shared_data(bench.KITTI)))
    by = {(r["outage"][1], r["config"]): r for r in rows}
    for L in (60.0, 90.0):
        odo = by[(L, "INS+odometer+NHC")]
        nhc = by[(L, "INS+NHC (no odometer)")]
        only = by[(L, "INS only")]
        assert odo["percent"] <= 1.0, (L, odo["percent"])
        assert nhc["percent"] <= (3.0 if L == 60.0 else 2.0), (L, nhc["percent"])
        assert only["percent"] > 2 * nhc["percent"]
        s, ss = odo["states"]["odo_scale"]
        assert abs(s - (1 / 1.005 - 1)) < 3 * ss
        p, ps = odo["states"]["mount_pitch"]
        assert 0.3 < np.degrees(p) < 0.7 and np.degrees(ps) < 0.1
        assert odo["latency_s"] is not None


@pytest.mark.slow
def test_comma2k19_outage_target(shared_data):
    """Real CAN speed, u-blox removed for 30 s: <= 5 m at the end of the outage, <= 3 m
    after removing the constant reference offset; phone pitch estimated 3-4 deg."""
    bench = _bench()
    table, run, _ = bench.comma_runs(bench.comma_inputs(shared_data(bench.COMMA)))
    row = {r["name"]: r for r in table}["INS/GNSS/odometry (centralized)"]
    assert row["outages"][0]["horizontal_error_end_m"] <= 5.0
    assert row["offset_removed"][0]["horizontal_error_end_m"] <= 3.0
    st = bench._states(run.solutions["INS/GNSS/odometry (centralized)"])
    assert 2.5 < np.degrees(st["mount_pitch"][0]) < 5.0
    assert 0.004 < st["odo_scale"][0] < 0.014


@pytest.mark.slow
def test_husky_gps_then_dead_reckoning(shared_data):
    """GPS for 60 s, then IMU + wheel odometry + NHC for 335 s: final error against the
    last GPS fixes <= 5 % of the distance, covered by the stated 1 sigma (filter sigma
    combined with the GPS's own 2 m)."""
    bench = _bench()
    r = bench.husky_runs(bench.husky_inputs(shared_data(bench.HUSKY)))
    row = {x["name"]: x for x in r["rows"]}["INS/GNSS/odometry (centralized)"]
    assert row["percent"] <= 5.0
    assert row["end_error_m"] <= np.hypot(row["sigma_h_m"], 2.0)
    assert r["distance_m"] > 250.0
