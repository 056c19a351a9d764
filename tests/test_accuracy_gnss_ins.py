"""Real-data GNSS/INS accuracy targets of issue #3, asserted on the very rows that
benchmarks/accuracy.py prints (docs/accuracy.md). Every figure is computed with
terranav.evaluate (METRICS.md). The shared-bench hour against the C++ reference is asserted
by tests/test_filter.py::test_one_hour_matches_cpp_reference_within_two_percent (not
repeated here); benchmarks/accuracy.py puts it in the table.

Targets that are not met are strict xfails whose reason carries the measured figures."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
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
    assert 0.03 < tc["offset_s"] < 0.08     # PROVENANCE: IMU lags by ~55 ms
    # the wide parabola (fit_rise) gives a finite formal sigma (16.7 ms measured)
    assert 0.005 < tc["std_s"] < 0.03 and not tc["at_bound"]


def test_kitti_reference_init_smoother_and_yaw_targets(kitti_rows):
    """Measured (benchmarks/accuracy.py, seed 0): smoother 0.655 m, yaw 0.289 deg with the
    timecal offset +45.2 ms and the likelihood-chosen noise of kitti_filter_config."""
    ok = _kitti_check(kitti_rows[0])
    assert ok["smoother"] and ok["yaw"], ok


@pytest.mark.xfail(strict=True, reason="measured (benchmarks/accuracy.py, seed 0): fwd 1.224 m (target "
                   "min(1.2, 0.35 x 4.491) = 1.2 m) with the timecal offset +45.2 ms; seeds 0-9 mean 1.556 m; "
                   "see docs/accuracy.md")
def test_kitti_reference_init_forward_target(kitti_rows):
    ok = _kitti_check(kitti_rows[0])
    assert ok["fwd"], ok


@pytest.mark.skipif(importlib.util.find_spec("terranav.align") is None, reason="terranav.align not landed")
@pytest.mark.xfail(strict=True, reason="measured (benchmarks/accuracy.py, align in-motion fit): fwd 1.945 m "
                   "(target 1.2), smoother 0.538 m (0.7, met), yaw 1.898 deg (0.3), scored from 10 s")
def test_kitti_self_initialized_targets(kitti_rows):
    assert len(kitti_rows) == 2
    ok = _kitti_check(kitti_rows[1])
    assert all(ok.values()), ok

