"""Real-data GNSS/INS accuracy targets of issue #3, asserted on the very rows that
benchmarks/accuracy.py prints (docs/accuracy.md). Every figure is computed with
terranav.evaluate (METRICS.md). The shared-bench hour against the C++ reference is asserted
by tests/test_filter.py::test_one_hour_matches_cpp_reference_within_two_percent (not
repeated here); benchmarks/accuracy.py puts it in the table.

Targets that are not met are strict xfails whose reason carries the measured figures."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from conftest import DATA, require_path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import accuracy  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def comma_rows():
    return accuracy.comma2k19_rows(folder=require_path(DATA / accuracy.COMMA))


@pytest.fixture(scope="module")
def cpet_rows():
    return accuracy.cpet_rows(folder=require_path(DATA / accuracy.CPET))


@pytest.fixture(scope="module")
def kitti_rows():
    return accuracy.kitti_rows(folder=require_path(DATA / accuracy.KITTI))


# --- comma2k19 ------------------------------------------------------------------------------
def test_comma2k19_gnss_input_is_the_documented_ublox_figure(comma_rows):
    for r in comma_rows:
        assert r.gnss_rmse_m == pytest.approx(1.47, abs=0.01)     # PROVENANCE: u-blox vs reference 1.47 m


def test_comma2k19_fixes_as_stamped_are_late_negative_control(comma_rows):
    """Without time calibration the fused solution is no better than the fixes: the
    along-track error the arrival stamps carry (~70 ms at 17 m/s) is systematic."""
    r = comma_rows[0]
    assert r.met is False
    assert r.fwd_rmse_m > r.gnss_rmse_m


def test_comma2k19_latency_state_beats_ublox(comma_rows):
    r = comma_rows[1]
    assert r.fwd_rmse_m <= r.gnss_rmse_m
    assert r.smooth_rmse_m < r.gnss_rmse_m
    lat = r.info["gnss_latency_state_s"]
    assert 0.02 < lat < 0.15 and r.info["gnss_latency_state_std_s"] < 0.03


def test_comma2k19_timecal_retimed_beats_ublox_raw_and_offset_removed(comma_rows):
    r = comma_rows[2]
    assert r.met
    assert r.fwd_rmse_m <= r.gnss_rmse_m and r.smooth_rmse_m < r.gnss_rmse_m
    o = r.offset_removed
    assert o["fwd_rmse_m"] < o["gnss_rmse_m"] and o["smooth_rmse_m"] < o["gnss_rmse_m"]
    # the speed/bearing velocity lags more than the position (u-blox smoothing), both late
    vel = -r.info["timecal_velocity"]["offset_s"]
    pos = -r.info["timecal_position"]["offset_s"]
    assert 0.08 < vel < 0.25 and r.info["timecal_velocity"]["std_s"] < 0.04
    assert 0.0 < pos < vel


# --- CPET -----------------------------------------------------------------------------------
def test_cpet_imu_start_recovered_without_the_reference(cpet_rows):
    """IMU + GPS only; the PROVENANCE's value came from the ground-truth yaw rate, and its
    analysis says the innovations are flat within +-0.1 s and worse 1-2 s away."""
    info = cpet_rows[0].info
    assert abs(info["imu_start_minus_provenance_s"]) < 1.0
    assert info["timecal"]["std_s"] < 0.2 and not info["timecal"]["at_bound"]


def test_cpet_gnss_ins_nhc_below_gps(cpet_rows):
    r = cpet_rows[1]
    assert r.gnss_rmse_m == pytest.approx(0.95, abs=0.01)           # PROVENANCE: rover GPS 0.95 m
    assert r.fwd_rmse_m < r.gnss_rmse_m
    assert r.smooth_rmse_m < r.gnss_rmse_m
    assert r.fwd_yaw_rmse_deg < cpet_rows[0].fwd_yaw_rmse_deg / 4   # NHC makes heading observable


# --- KITTI ----------------------------------------------------------------------------------
def _kitti_check(r):
    f_lim = min(1.2, 0.35 * r.gnss_rmse_m)
    return {"fwd": r.fwd_rmse_m <= f_lim, "smoother": r.smooth_rmse_m <= 0.7, "yaw": r.fwd_yaw_rmse_deg <= 0.3}


def test_kitti_timecal_offset_matches_provenance(kitti_rows):
    tc = kitti_rows[0].info["timecal"]
    assert 0.03 < tc["offset_s"] < 0.08     # PROVENANCE: IMU lags by ~55 ms (measured +52.4 ms)
    # the wide parabola (fit_rise) gives a finite formal sigma (12.3 ms measured)
    assert 0.005 < tc["std_s"] < 0.03 and not tc["at_bound"]


def test_kitti_reference_init_targets(kitti_rows):
    """Measured (benchmarks/accuracy.py, seed 0): forward 1.126 m, smoother 0.624 m, yaw
    0.253 deg with the timecal offset +52.4 ms, the OXTS velocity re-timed with the IMU and
    the likelihood-chosen noise of examples/kitti_0042_highway.toml (seeds 0-9: mean forward
    1.499 m)."""
    r = kitti_rows[0]
    ok = _kitti_check(r)
    assert all(ok.values()), (ok, r.fwd_rmse_m, r.smooth_rmse_m, r.fwd_yaw_rmse_deg)


def test_run_kitti_reproduces_the_benchmark_row(kitti_rows):
    """`terranav kitti --mode gnss-ins --time-offset estimate --smoother` runs the same
    experiment: same offset, same figures, the initial velocity re-timed with the IMU."""
    from terranav.kitti_experiment import run_kitti

    m = run_kitti(require_path(DATA / accuracy.KITTI), mode="gnss-ins", time_offset="estimate", smoother=True,
                  write_report=False)
    r = kitti_rows[0]
    assert m["time_offset"]["offset_s"] == pytest.approx(r.info["timecal"]["offset_s"], abs=1e-12)
    assert m["init_velocity_offset_s"] == m["time_offset"]["offset_s"]
    assert m["horizontal_rmse_m"] == pytest.approx(r.fwd_rmse_m, rel=1e-9)
    assert m["smoothed"]["horizontal_rmse_m"] == pytest.approx(r.smooth_rmse_m, rel=1e-9)
    assert m["yaw_rmse_deg"] == pytest.approx(r.fwd_yaw_rmse_deg, rel=1e-9)


def test_kitti_self_initialized_runs_are_reported_and_beat_the_fixes(kitti_rows):
    """Nothing from the reference, the time offset included (estimated after the in-motion
    alignment: +11.0 +- 43.5 ms and -79.4 +- 32.3 ms measured, weak because the alignment
    consumes the opening turn). Measured through the pipeline (`terranav kitti --init self`),
    scored from 10 s: GNSS/INS 1.900 m forward, 0.604 m smoothed, yaw 1.464 deg; with NHC
    (odometer.nhc_without_odometer: no mounting states) 1.781 m, 1.278 m, 0.998 deg (GNSS input
    4.553 m). Before the one path, hand-built with the mounting estimated and the IMU re-aligned
    after the offset: 1.904 / 0.603 / 1.558 and 1.529 / 0.820 / 1.288."""
    assert len(kitti_rows) == 4
    for r in kitti_rows[1:3]:
        assert "self-initialized" in r.configuration and "align" in r.info
        assert r.fwd_rmse_m < 0.45 * r.gnss_rmse_m, r
        assert r.smooth_rmse_m < 0.3 * r.gnss_rmse_m, r
    assert kitti_rows[1].smooth_rmse_m < 0.25 * kitti_rows[1].gnss_rmse_m
    # the constraint makes the heading observable on the straights (CPET: 4x)
    assert kitti_rows[2].fwd_yaw_rmse_deg < kitti_rows[1].fwd_yaw_rmse_deg


def test_kitti_shipped_example_row(kitti_rows):
    """`terranav run examples/kitti_0042_highway.toml` as shipped (GNSS/INS/odometry, one 60 s
    outage). Measured: 1.744 m forward, 1.311 m smoothed, yaw 0.465 deg, outage max 4.14 m."""
    r = kitti_rows[3]
    assert "kitti_0042_highway.toml" in r.configuration and len(r.info["outages"]) == 1
    assert r.fwd_rmse_m < 0.5 * r.gnss_rmse_m and r.smooth_rmse_m < r.fwd_rmse_m
    assert r.info["outages"][0]["horizontal_error_max_m"] < 5.0


@pytest.mark.xfail(strict=True, reason="measured (benchmarks/accuracy.py, align in-motion fit, time offset "
                   "estimated after it): fwd 1.900 m (target 1.2), smoother 0.604 m (0.7, met), yaw 1.464 deg "
                   "(0.3), scored from 10 s; the issue asks only to report this run")
def test_kitti_self_initialized_meets_the_reference_init_targets(kitti_rows):
    ok = _kitti_check(kitti_rows[1])
    assert all(ok.values()), ok
